//! The per-cycle trace of a run: one [`CycleRecord`] per robot state, streamed to `run.csv`
//! (and the wall-clock compute time to `timing.csv`) as the run goes. Memory does not grow with
//! the run's duration.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};

use crate::cycles::CycleRecord;

const RUN_HEADER: &str = "time_s,answered,ee_des_x,ee_des_y,ee_des_z,ee_x,ee_y,ee_z,\
                          torso_x,torso_y,torso_z,v_fwd_planned,v_fwd_measured,v_lat,pitch,roll,\
                          mode,joint_limit_violation,fallen,faults,gripper_width_m";

/// Streams records to `run.csv` (what the robot and the planner did: reproducible in lockstep)
/// and `timing.csv` (the wall-clock compute time of each cycle).
pub struct TraceWriter {
    run: BufWriter<File>,
    timing: BufWriter<File>,
    rows: u64,
}

impl TraceWriter {
    /// Creates both files and writes their headers.
    pub fn create(run_path: &Path, timing_path: &Path) -> Result<Self> {
        let open = |p: &Path| -> Result<BufWriter<File>> {
            let f = File::create(p).with_context(|| format!("creating {}", p.display()))?;
            Ok(BufWriter::new(f))
        };
        let mut w = Self {
            run: open(run_path)?,
            timing: open(timing_path)?,
            rows: 0,
        };
        writeln!(w.run, "{RUN_HEADER}")?;
        writeln!(w.timing, "time_s,compute_us")?;
        Ok(w)
    }

    /// Appends one cycle to both files.
    pub fn write(&mut self, r: &CycleRecord) -> Result<()> {
        writeln!(self.timing, "{:.4},{:.2}", r.time_s, r.compute_us)?;
        writeln!(
            self.run,
            "{:.4},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{:.6},{:.6},{},{},{},{},{:.6}",
            r.time_s,
            u8::from(r.answered),
            r.ee_desired_m[0],
            r.ee_desired_m[1],
            r.ee_desired_m[2],
            r.ee_actual_m[0],
            r.ee_actual_m[1],
            r.ee_actual_m[2],
            r.torso_position_m[0],
            r.torso_position_m[1],
            r.torso_position_m[2],
            r.forward_speed_planned_mps,
            r.forward_speed_measured_mps,
            r.lateral_speed_mps,
            r.pitch_rad,
            r.roll_rad,
            r.mode as u32,
            u8::from(r.joint_limit_violation),
            u8::from(r.fallen),
            r.faults,
            r.gripper_width_m,
        )?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes both files to disk; returns the rows written (headers excluded).
    pub fn finish(mut self) -> Result<u64> {
        self.run.flush()?;
        self.timing.flush()?;
        self.run.get_ref().sync_data()?;
        self.timing.get_ref().sync_data()?;
        Ok(self.rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycles::tests::record;

    #[test]
    fn rows_are_streamed_one_per_record() {
        let dir = std::env::temp_dir().join(format!("tita-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let (run, timing) = (dir.join("run.csv"), dir.join("timing.csv"));
        let mut w = TraceWriter::create(&run, &timing).expect("create");
        for k in 0..500 {
            let mut r = record(k as f64 * 1e-2, [0.1, 0.0, 0.8], [0.1, 0.0, 0.81]);
            r.answered = k % 7 != 0;
            w.write(&r).expect("write");
        }
        assert_eq!(w.finish().expect("finish"), 500);
        let text = std::fs::read_to_string(&run).expect("read");
        assert_eq!(text.lines().count(), 501);
        let unanswered = text
            .lines()
            .skip(1)
            .filter(|l| l.split(',').nth(1) == Some("0"))
            .count();
        assert_eq!(unanswered, 72);
        let timing = std::fs::read_to_string(&timing).expect("read timing");
        assert_eq!(timing.lines().count(), 501);
        std::fs::remove_dir_all(&dir).ok();
    }
}
