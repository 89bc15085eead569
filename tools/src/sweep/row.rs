//! A row of a sweep's table: one target (and parameter value) and what its run measured, as
//! `tita run` judges it. Rows hold no wall-clock figure, so a sweep's table is the same to the
//! byte whatever the workers and the shards.

use serde::{Deserialize, Serialize};

use super::job::Job;
use crate::run::report::RunSummary;

/// One target's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The target's place in the sweep (targets × values, the values innermost).
    pub index: u64,
    /// The `--set` value of this run (empty without `--set`).
    pub value: String,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    /// Simulated time of the run after the task's first cycle, s.
    pub duration_s: f64,
    /// The planner found the target within the robot's reach (empty when the run could not
    /// be judged).
    pub reachable: Option<bool>,
    /// Where the plan ended: the target, or the closest reachable point to it (empty when the
    /// plan never got there).
    pub goal_x_m: Option<f64>,
    pub goal_y_m: Option<f64>,
    pub goal_z_m: Option<f64>,
    /// |target − EE| at the end, m.
    pub final_error_m: f64,
    /// Largest per-axis |target − EE| over the last steady-state window, m.
    pub steady_error_max_m: f64,
    /// Largest per-axis |goal − EE| over the last steady-state window, m (the figure an
    /// unreachable target is judged by; NaN without a goal).
    pub steady_error_to_goal_max_m: f64,
    pub tracking_error_rms_m: f64,
    pub tracking_error_max_m: f64,
    /// Largest |planned − measured| forward speed of the torso, m/s.
    pub speed_error_max_mps: f64,
    /// Largest |pitch| and |roll| after the start's settling, rad.
    pub pitch_max_rad: f64,
    pub roll_max_rad: f64,
    pub relaxed_cycles: u64,
    pub failed_cycles: u64,
    pub fell: bool,
    /// `pass`, `fail` or `incomplete`, as `tita run` says.
    pub verdict: String,
    /// Everything the run did not do as asked, `; `-separated.
    pub problems: String,
}

fn max3(v: &[f64; 3]) -> f64 {
    // NaN-propagating: a missing figure stays missing.
    if v.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        v.iter().fold(0.0f64, |a, b| a.max(*b))
    }
}

fn one_line(text: &str) -> String {
    text.replace(['\n', '\r'], " ")
}

impl Row {
    /// The row of a judged run.
    pub fn from_summary(job: &Job, s: &RunSummary) -> Self {
        let goal = s.ee.goal_m;
        let f = s.ee.final_error_m;
        Self {
            reachable: Some(!s.planner.counters.target_unreachable),
            goal_x_m: goal.map(|g| g[0]),
            goal_y_m: goal.map(|g| g[1]),
            goal_z_m: goal.map(|g| g[2]),
            final_error_m: (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt(),
            steady_error_max_m: max3(&s.ee.steady_error_max_m),
            steady_error_to_goal_max_m: max3(&s.ee.steady_error_to_goal_max_m),
            tracking_error_rms_m: s.ee.tracking_error_rms_m,
            tracking_error_max_m: s.ee.tracking_error_max_m,
            speed_error_max_mps: s.torso.velocity_error_max_mps,
            pitch_max_rad: s.torso.pitch_max_rad,
            roll_max_rad: s.torso.roll_max_rad,
            relaxed_cycles: s.planner.status_counts.relaxed,
            failed_cycles: s.planner.status_counts.failed,
            fell: s.fell,
            verdict: s.verdict.clone(),
            problems: one_line(&s.problems.join("; ")),
            ..Self::failed(job, "")
        }
    }

    /// The row of a target whose run could not be judged (its worker died, the loop could not
    /// be built): no figures, `fail`, and why.
    pub fn failed(job: &Job, why: &str) -> Self {
        Self {
            index: job.index,
            value: job.value.clone(),
            x_m: job.target_m[0],
            y_m: job.target_m[1],
            z_m: job.target_m[2],
            duration_s: job.duration_s,
            reachable: None,
            goal_x_m: None,
            goal_y_m: None,
            goal_z_m: None,
            final_error_m: f64::NAN,
            steady_error_max_m: f64::NAN,
            steady_error_to_goal_max_m: f64::NAN,
            tracking_error_rms_m: f64::NAN,
            tracking_error_max_m: f64::NAN,
            speed_error_max_mps: f64::NAN,
            pitch_max_rad: f64::NAN,
            roll_max_rad: f64::NAN,
            relaxed_cycles: 0,
            failed_cycles: 0,
            fell: false,
            verdict: "fail".into(),
            problems: one_line(why),
        }
    }

    /// The row as one CSV record (no header), `\n`-terminated.
    pub fn to_csv_line(&self) -> Result<String, csv::Error> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(self)?;
        let bytes = w
            .into_inner()
            .map_err(|e| csv::Error::from(std::io::Error::other(e.to_string())))?;
        Ok(String::from_utf8_lossy(&bytes).into_owned())
    }

    /// A row from one CSV record (no header).
    pub fn from_csv_line(line: &str) -> Result<Self, csv::Error> {
        let mut r = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes());
        match r.deserialize().next() {
            Some(row) => row,
            None => Err(csv::Error::from(std::io::Error::other("an empty line"))),
        }
    }
}

/// The header of a sweep's CSV table, `\n`-terminated.
pub fn csv_header() -> String {
    // The header is the field names in order; serialising a row with headers writes it first.
    let row = Row::failed(
        &Job {
            index: 0,
            value: String::new(),
            target_m: [0.0; 3],
            duration_s: 0.0,
        },
        "",
    );
    let mut w = csv::Writer::from_writer(Vec::new());
    let text = w
        .serialize(&row)
        .ok()
        .and_then(|()| w.into_inner().ok())
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default();
    text.lines()
        .next()
        .map_or(String::new(), |h| format!("{h}\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_survives_its_csv_line_bit_for_bit() {
        let job = Job {
            index: 7,
            value: "0.3".into(),
            target_m: [0.1, -0.2, 0.30000000000000004],
            duration_s: 4.5,
        };
        let mut row = Row::failed(&job, "a, \"quoted\"\nproblem");
        row.goal_x_m = Some(1.0 / 3.0);
        row.tracking_error_max_m = 5.8e-4;
        let line = row.to_csv_line().expect("line");
        assert_eq!(line.matches('\n').count(), 1, "{line}");
        let back = Row::from_csv_line(&line).expect("parse");
        assert_eq!(back.to_csv_line().expect("line"), line);
        assert_eq!(back.goal_x_m, Some(1.0 / 3.0));
        assert_eq!(back.z_m, 0.30000000000000004);
        assert!(back.final_error_m.is_nan());
        assert_eq!(back.problems, "a, \"quoted\" problem");
        assert!(csv_header().starts_with("index,value,x_m,y_m,z_m,duration_s,reachable,"));
    }
}
