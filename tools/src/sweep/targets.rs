//! The targets of a sweep: a grid over the workspace (`--grid x=A:B:STEP,y=...,z=...`) or a
//! list read from a CSV file (`--targets FILE`, columns `x`, `y`, `z`).

use std::path::Path;

/// Targets a sweep runs without `--yes`.
pub const MAX_TARGETS_UNASKED: u64 = 100_000;
/// Runs a sweep holds at all (about 6 GB of table; 800 days of one worker).
pub const MAX_TARGETS: u64 = 20_000_000;

/// A grid value is rounded to this many decimals (so that `0.1 + 2 × 0.1` is 0.3, as written).
const DECIMALS: i32 = 9;

/// Why a target set could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TargetsError {
    #[error("--grid: {0}")]
    Grid(String),
    #[error("--grid: the grid is empty ({0})")]
    Empty(String),
    #[error(
        "--grid: {count} targets, more than {MAX_TARGETS_UNASKED}; pass --yes to run them all"
    )]
    TooMany { count: f64 },
    #[error("--grid: {count} targets, more than a sweep holds ({MAX_TARGETS})")]
    Beyond { count: f64 },
    #[error("--targets {file}: {reason}")]
    File { file: String, reason: String },
}

/// One axis of a grid: `A:B:STEP` (A, A + STEP, ... up to B, B included when it lies on the
/// step) or a single value.
fn axis_values(name: &str, text: &str) -> Result<(f64, f64, f64), TargetsError> {
    let number = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| TargetsError::Grid(format!("{name}: {t:?} is not a finite number")))
    };
    let parts: Vec<&str> = text.split(':').collect();
    match parts.as_slice() {
        [v] => {
            let v = number(v)?;
            Ok((v, v, 1.0))
        }
        [a, b, step] => {
            let (a, b, step) = (number(a)?, number(b)?, number(step)?);
            if step <= 0.0 {
                return Err(TargetsError::Grid(format!(
                    "{name}: the step {step} must be positive"
                )));
            }
            if b < a {
                return Err(TargetsError::Empty(format!("{name}: {b} is below {a}")));
            }
            Ok((a, b, step))
        }
        _ => Err(TargetsError::Grid(format!(
            "{name}={text}: an axis is A:B:STEP or a single value"
        ))),
    }
}

/// How many values `A:B:STEP` holds: B counts when it lies on the step (within a millionth of
/// a step, what decimal steps miss by in binary).
fn axis_count((a, b, step): (f64, f64, f64)) -> f64 {
    ((b - a) / step + 1e-6).floor() + 1.0
}

fn round(v: f64) -> f64 {
    let scale = 10f64.powi(DECIMALS);
    let r = (v * scale).round() / scale;
    // No negative zero in a table.
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// The targets of `--grid x=A:B:STEP,y=...,z=...`, x outermost and z innermost. More than
/// [`MAX_TARGETS_UNASKED`] are refused unless `allow_many`.
pub fn parse_grid(text: &str, allow_many: bool) -> Result<Vec<[f64; 3]>, TargetsError> {
    let mut axes: [Option<(f64, f64, f64)>; 3] = [None; 3];
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, spec) = item.split_once('=').ok_or_else(|| {
            TargetsError::Grid(format!("{item:?}: an axis is NAME=A:B:STEP (x, y or z)"))
        })?;
        let k = match name.trim() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            other => {
                return Err(TargetsError::Grid(format!(
                    "unknown axis {other:?} (x, y or z)"
                )))
            }
        };
        if axes[k].is_some() {
            return Err(TargetsError::Grid(format!("axis {name} given twice")));
        }
        axes[k] = Some(axis_values(name.trim(), spec)?);
    }
    let missing: Vec<&str> = ["x", "y", "z"]
        .iter()
        .zip(&axes)
        .filter(|(_, a)| a.is_none())
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        return Err(TargetsError::Grid(format!(
            "no value for {} (give each of x, y and z a range or a single value)",
            missing.join(", ")
        )));
    }
    let axes = axes.map(|a| a.unwrap_or((0.0, 0.0, 1.0)));
    let counts = axes.map(axis_count);
    let count = counts.iter().product::<f64>();
    if count > MAX_TARGETS as f64 || !count.is_finite() {
        return Err(TargetsError::Beyond { count });
    }
    if count > MAX_TARGETS_UNASKED as f64 && !allow_many {
        return Err(TargetsError::TooMany { count });
    }
    let values = |k: usize| -> Vec<f64> {
        let (a, _, step) = axes[k];
        (0..counts[k] as u64)
            .map(|i| round(a + i as f64 * step))
            .collect()
    };
    let (xs, ys, zs) = (values(0), values(1), values(2));
    let mut targets = Vec::with_capacity(count as usize);
    for x in &xs {
        for y in &ys {
            for z in &zs {
                targets.push([*x, *y, *z]);
            }
        }
    }
    Ok(targets)
}

/// The targets of a CSV file with a header naming the columns `x`, `y` and `z` (m; other
/// columns are ignored), in the file's order.
pub fn read_csv(path: &Path, allow_many: bool) -> Result<Vec<[f64; 3]>, TargetsError> {
    let file = path.display().to_string();
    let err = |reason: String| TargetsError::File {
        file: file.clone(),
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| err(e.to_string()))?;
    let headers = reader.headers().map_err(|e| err(e.to_string()))?.clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| err(format!("no column {name:?} in the header {headers:?}")))
    };
    let cols = [column("x")?, column("y")?, column("z")?];
    let mut targets = Vec::new();
    for (i, record) in reader.records().enumerate() {
        // Line 1 is the header.
        let line = i + 2;
        let record = record.map_err(|e| err(format!("line {line}: {e}")))?;
        let mut t = [0.0; 3];
        for (k, c) in cols.iter().enumerate() {
            let text = record.get(*c).unwrap_or("");
            t[k] = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(format!(
                        "line {line}: {} = {text:?} is not a finite number",
                        ["x", "y", "z"][k]
                    ))
                })?;
        }
        targets.push(t);
        if targets.len() as u64 > MAX_TARGETS
            || (targets.len() as u64 > MAX_TARGETS_UNASKED && !allow_many)
        {
            return Err(err(format!(
                "more than {MAX_TARGETS_UNASKED} targets; pass --yes to run them all"
            )));
        }
    }
    if targets.is_empty() {
        return Err(err("no targets (a header and no rows)".into()));
    }
    Ok(targets)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_end_of_a_range_counts_when_it_lies_on_the_step() {
        let t = parse_grid("x=0:1:0.5,y=0,z=0.8", false).expect("grid");
        assert_eq!(t, vec![[0.0, 0.0, 0.8], [0.5, 0.0, 0.8], [1.0, 0.0, 0.8]]);
        let t = parse_grid("x=0:1:0.4,y=0,z=0.8", false).expect("grid");
        assert_eq!(t.iter().map(|t| t[0]).collect::<Vec<_>>(), [0.0, 0.4, 0.8]);
        // Decimal steps land on their decimal values.
        let t = parse_grid("x=0.1:0.3:0.1,y=-0.2:0.2:0.2,z=0.8", false).expect("grid");
        assert_eq!(t.len(), 9);
        assert_eq!(t[8], [0.3, 0.2, 0.8]);
        assert_eq!(t[3], [0.2, -0.2, 0.8]);
    }

    #[test]
    fn the_grid_runs_x_outermost_and_z_innermost() {
        let t = parse_grid("z=0.5:0.6:0.1, x=1:2:1, y=0", false).expect("grid");
        assert_eq!(
            t,
            vec![
                [1.0, 0.0, 0.5],
                [1.0, 0.0, 0.6],
                [2.0, 0.0, 0.5],
                [2.0, 0.0, 0.6]
            ]
        );
    }

    #[test]
    fn bad_grids_are_refused_by_name() {
        let err = |t: &str| parse_grid(t, false).expect_err(t).to_string();
        assert!(err("x=1:0:0.1,y=0,z=0").contains("empty"));
        assert!(err("x=0:1:0,y=0,z=0").contains("step 0 must be positive"));
        assert!(err("x=0:1:0.1,y=0").contains("no value for z"));
        assert!(err("x=0:1,y=0,z=0").contains("A:B:STEP"));
        assert!(err("x=0,y=0,z=nan").contains("not a finite number"));
        assert!(err("x=0,y=0,w=0").contains("unknown axis"));
        assert!(err("x=0,x=1,y=0,z=0").contains("twice"));
        assert!(err("").contains("no value for x, y, z"));
        let many = "x=0:99:1,y=0:99:1,z=0:10:1";
        assert_eq!(
            parse_grid(many, false),
            Err(TargetsError::TooMany { count: 110_000.0 })
        );
        assert_eq!(parse_grid(many, true).map(|t| t.len()), Ok(110_000));
        let tiny = "x=0:1:1e-300,y=0,z=0";
        assert!(matches!(
            parse_grid(tiny, true),
            Err(TargetsError::Beyond { .. })
        ));
    }

    #[test]
    fn a_csv_list_is_read_by_its_column_names() {
        let dir = std::env::temp_dir().join(format!("tita-targets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("t.csv");
        std::fs::write(&p, "name,z,y,x\na,0.8,0,2\nb, 0.9 ,-0.5,1.5\n").expect("write");
        assert_eq!(
            read_csv(&p, false),
            Ok(vec![[2.0, 0.0, 0.8], [1.5, -0.5, 0.9]])
        );
        std::fs::write(&p, "x,y,z\n1,2,inf\n").expect("write");
        let e = read_csv(&p, false).expect_err("inf").to_string();
        assert!(e.contains("line 2: z = \"inf\""), "{e}");
        std::fs::write(&p, "x,y\n1,2\n").expect("write");
        assert!(read_csv(&p, false)
            .expect_err("no z")
            .to_string()
            .contains("no column \"z\""));
        std::fs::write(&p, "x,y,z\n").expect("write");
        assert!(read_csv(&p, false)
            .expect_err("empty")
            .to_string()
            .contains("no targets"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
