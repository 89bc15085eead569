//! The run's figure (`run.png`), drawn from the decimated trace, and figures of time series.
//!
//! Text is drawn with the font shipped in `tools/fonts` (DejaVu Sans, its licence beside it)
//! through plotters' pure-Rust `ab_glyph` path: no system font library is needed.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::Result;
use plotters::prelude::*;

use crate::cycles::CycleRecord;

/// One line of a panel: name, colour, (x, y) points.
pub type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// The plots' font: DejaVu Sans (Bitstream Vera licence, `tools/fonts/LICENSE`).
const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers [`FONT`] as plotters' `sans-serif` (once per process).
pub(crate) fn register_font() -> Result<()> {
    static LOADED: OnceLock<bool> = OnceLock::new();
    if *LOADED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    }) {
        Ok(())
    } else {
        anyhow::bail!("plot: the built-in font does not load")
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Axis ranges of one panel.
#[derive(Debug, Clone, Copy)]
struct Ranges {
    x: (f64, f64),
    y: (f64, f64),
}

fn span(points: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = points.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    (lo <= hi).then_some((lo, hi))
}

impl Ranges {
    /// Over all series, padded vertically; a panel whose series are all empty (no answered
    /// cycle) still gets axes.
    fn of(series: &[Series<'_>]) -> Self {
        let x = span(series.iter().flat_map(|s| s.2.iter().map(|p| p.0))).unwrap_or((0.0, 1.0));
        let (lo, hi) =
            span(series.iter().flat_map(|s| s.2.iter().map(|p| p.1))).unwrap_or((0.0, 1.0));
        let pad = ((hi - lo) * 0.08).max(1e-4);
        Self {
            x: (x.0, x.1.max(x.0 + 1e-3)),
            y: (lo - pad, hi + pad),
        }
    }

    /// Ranges with the same metres per pixel on both axes for an area of `width` × `height`
    /// pixels, centred on the series.
    fn to_scale(series: &[Series<'_>], width: u32, height: u32) -> Self {
        let r = Self::of(series);
        let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
        let per_px = ((r.x.1 - r.x.0) / w).max((r.y.1 - r.y.0) / h) * 1.1;
        let (cx, cy) = ((r.x.0 + r.x.1) / 2.0, (r.y.0 + r.y.1) / 2.0);
        Self {
            x: (cx - per_px * w / 2.0, cx + per_px * w / 2.0),
            y: (cy - per_px * h / 2.0, cy + per_px * h / 2.0),
        }
    }
}

/// One panel: series of (x, y) points, and crosses at `marks`.
fn panel(
    area: &Area<'_>,
    title: &str,
    labels: (&str, &str),
    ranges: Ranges,
    series: &[Series<'_>],
    marks: &[(&str, (f64, f64))],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow::anyhow!("plot: {e}");
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(64)
        .build_cartesian_2d(ranges.x.0..ranges.x.1, ranges.y.0..ranges.y.1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(labels.0)
        .y_desc(labels.1)
        .draw()
        .map_err(|e| err(&e))?;
    for (name, color, points) in series {
        let c = *color;
        chart
            .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    for (name, at) in marks {
        chart
            .draw_series(std::iter::once(Cross::new(*at, 8, BLACK.stroke_width(3))))
            .map_err(|e| err(&e))?
            .label(*name)
            .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

/// A PNG with the panels of the paper's Fig. 2(b), EE x and z desired vs actual, torso forward
/// speed planned vs measured, torso pitch and roll, and what a target off the straight line
/// needs besides: EE y, and a top view of the torso and EE paths with the target (`target_m`;
/// `None`: none marked). A run whose tasks asked for the tool's orientation gets a panel of its
/// error too, against the planner's reference and against the task's orientation.
pub fn write_plot(records: &[CycleRecord], target_m: Option<[f64; 3]>, path: &Path) -> Result<()> {
    // About 2000 points per series are plenty for an 800-pixel-wide panel; cycles the planner
    // did not answer have no planned values and are left out of those series.
    let step = (records.len() / 2000).max(1);
    let pick = |f: &dyn Fn(&CycleRecord) -> (f64, f64)| -> Vec<(f64, f64)> {
        records
            .iter()
            .step_by(step)
            .map(f)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect()
    };
    let over_time = |f: &'static dyn Fn(&CycleRecord) -> f64| pick(&|r| (r.time_s, f(r)));
    register_font()?;
    let orientation = records.iter().any(|r| r.orientation_error_rad.is_finite());
    let rows = if orientation { 4 } else { 3 };
    let root = BitMapBackend::new(path, (1600, 500 * rows)).into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
    let panels = root.split_evenly((rows as usize, 2));
    let time = "time (s)";
    for (area, axis, name) in [
        (&panels[0], 0, "x"),
        (&panels[2], 1, "y"),
        (&panels[1], 2, "z"),
    ] {
        let series = [
            ("desired", BLUE, pick(&|r| (r.time_s, r.ee_desired_m[axis]))),
            ("actual", RED, pick(&|r| (r.time_s, r.ee_actual_m[axis]))),
        ];
        let label = format!("{name} (m)");
        let title = format!("End effector {name}");
        panel(
            area,
            &title,
            (time, &label),
            Ranges::of(&series),
            &series,
            &[],
        )?;
    }
    let top = [
        (
            "torso",
            GREEN,
            pick(&|r| (r.torso_position_m[0], r.torso_position_m[1])),
        ),
        (
            "EE desired",
            BLUE,
            pick(&|r| (r.ee_desired_m[0], r.ee_desired_m[1])),
        ),
        (
            "EE actual",
            RED,
            pick(&|r| (r.ee_actual_m[0], r.ee_actual_m[1])),
        ),
    ];
    let marks: Vec<(&str, (f64, f64))> = target_m
        .map(|t| ("target", (t[0], t[1])))
        .into_iter()
        .collect();
    let mut with_target = top.to_vec();
    with_target.push(("", BLACK, marks.iter().map(|m| m.1).collect()));
    let (w, h) = panels[3].dim_in_pixel();
    // Leave out the label areas (64 px left, 32 px below) and the caption from the scale.
    let ranges = Ranges::to_scale(&with_target, w.saturating_sub(80), h.saturating_sub(70));
    panel(
        &panels[3],
        "Top view",
        ("x (m)", "y (m)"),
        ranges,
        &top,
        &marks,
    )?;
    let speed = [
        ("planned", BLUE, over_time(&|r| r.forward_speed_planned_mps)),
        (
            "measured",
            RED,
            over_time(&|r| r.forward_speed_measured_mps),
        ),
    ];
    let labels = (time, "speed (m/s)");
    panel(
        &panels[4],
        "Torso forward speed",
        labels,
        Ranges::of(&speed),
        &speed,
        &[],
    )?;
    let attitude = [
        ("pitch", BLUE, over_time(&|r| r.pitch_rad)),
        ("roll", RED, over_time(&|r| r.roll_rad)),
    ];
    let labels = (time, "angle (rad)");
    panel(
        &panels[5],
        "Torso attitude",
        labels,
        Ranges::of(&attitude),
        &attitude,
        &[],
    )?;
    if orientation {
        let errors = [
            (
                "against the reference",
                BLUE,
                over_time(&|r| r.orientation_tracking_error_rad * 1e3),
            ),
            (
                "against the target",
                RED,
                over_time(&|r| r.orientation_error_rad * 1e3),
            ),
        ];
        panel(
            &panels[6],
            "Tool orientation error",
            (time, "error (mrad)"),
            Ranges::of(&errors),
            &errors,
            &[],
        )?;
    }
    root.present().map_err(|e| anyhow::anyhow!("plot: {e}"))?;
    Ok(())
}

/// One panel of a [`write_series_plot`] figure.
pub struct SeriesPanel<'a> {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series<'a>>,
}

/// A PNG of panels of time series, two per row (x: time in s).
pub fn write_series_plot(panels: &[SeriesPanel<'_>], path: &Path) -> Result<()> {
    register_font()?;
    let rows = panels.len().div_ceil(2).max(1);
    let height = u32::try_from(rows * 500).unwrap_or(u32::MAX);
    let root = BitMapBackend::new(path, (1600, height)).into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
    let areas = root.split_evenly((rows, 2));
    for (area, p) in areas.iter().zip(panels) {
        panel(
            area,
            &p.title,
            ("time (s)", &p.y_label),
            Ranges::of(&p.series),
            &p.series,
            &[],
        )?;
    }
    root.present().map_err(|e| anyhow::anyhow!("plot: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycles::tests::record;

    #[test]
    fn plot_is_written_even_without_answered_cycles() {
        let dir = std::env::temp_dir().join(format!("tita-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let mut records: Vec<CycleRecord> = (0..500)
            .map(|k| {
                let t = k as f64 * 1e-2;
                record(t, [t.sin(), 0.0, 0.8], [t.sin(), 0.0, 0.81])
            })
            .collect();
        let png = dir.join("run.png");
        write_plot(&records, Some([1.0, 0.0, 0.8]), &png).expect("plot");
        assert_eq!(&std::fs::read(&png).expect("read png")[1..4], b"PNG");
        for r in &mut records {
            r.answered = false;
            r.ee_desired_m = [f64::NAN; 3];
            r.forward_speed_planned_mps = f64::NAN;
        }
        write_plot(&records, None, &png).expect("plot of unanswered cycles");
        let height = |png: &Path| {
            let b = std::fs::read(png).expect("read png");
            u32::from_be_bytes([b[20], b[21], b[22], b[23]])
        };
        assert_eq!(height(&png), 1500);
        // A run with an orientation task: a fourth row with its panel.
        for (k, r) in records.iter_mut().enumerate() {
            r.orientation_error_rad = 1e-3 / (1.0 + k as f64);
        }
        write_plot(&records, None, &png).expect("plot with the orientation");
        assert_eq!(height(&png), 2000);
        std::fs::remove_dir_all(&dir).ok();
    }
}
