//! The per-cycle trace of a run: one [`CycleRecord`] per robot state, streamed to `run.csv`
//! (and the wall-clock compute time to `timing.csv`) as the run goes, and a decimated copy for
//! the plot. Memory does not grow with the run's duration.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};
use shared_types::msg::CycleMode;

/// One control cycle as seen from outside both services: a robot state and, when the planner
/// answered it, the command and status of that answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Robot clock, s.
    pub time_s: f64,
    /// The planner answered this state (a command and a status for it were seen). When it did
    /// not (a stall, a late answer overtaken by a newer one), the planner's fields are NaN.
    pub answered: bool,
    /// Desired EE position of the planner's trajectory, m.
    pub ee_desired_m: [f64; 3],
    /// Measured tool centre point, m.
    pub ee_actual_m: [f64; 3],
    /// Torso position in the world, m.
    pub torso_position_m: [f64; 3],
    /// Forward speed the planner commanded, m/s.
    pub forward_speed_planned_mps: f64,
    /// Measured forward speed along the torso heading, m/s.
    pub forward_speed_measured_mps: f64,
    /// Measured lateral speed (across the heading), m/s.
    pub lateral_speed_mps: f64,
    pub pitch_rad: f64,
    pub roll_rad: f64,
    /// Planner cycle compute time, µs.
    pub compute_us: f64,
    pub mode: CycleMode,
    /// Any joint outside its range in this cycle's state.
    pub joint_limit_violation: bool,
    /// The robot side reported a fall.
    pub fallen: bool,
    /// The fault bits of the state (`robot_flags::ARM_FAULT`, `BASE_FAULT`,
    /// `FEEDBACK_STALE`): the robot side is not following commands.
    pub faults: u32,
}

const RUN_HEADER: &str = "time_s,answered,ee_des_x,ee_des_y,ee_des_z,ee_x,ee_y,ee_z,\
                          torso_x,torso_y,torso_z,v_fwd_planned,v_fwd_measured,v_lat,pitch,roll,\
                          mode,joint_limit_violation,fallen,faults";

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
            "{:.4},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{:.6},{:.6},{},{},{},{}",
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

/// A bounded, evenly spaced subset of the records for the plot: every `stride`-th record; when
/// full, every other one is dropped and the stride doubles. A plot of any duration keeps
/// between `capacity / 2` and `capacity` points.
#[derive(Debug, Clone)]
pub struct Decimated<T = CycleRecord> {
    points: Vec<T>,
    stride: u64,
    seen: u64,
}

impl<T: Copy> Decimated<T> {
    /// At most `capacity` (at least 2) points.
    pub fn new(capacity: usize) -> Self {
        Self {
            points: Vec::with_capacity(capacity.max(2)),
            stride: 1,
            seen: 0,
        }
    }

    pub fn push(&mut self, r: &T) {
        if self.seen.is_multiple_of(self.stride) {
            if self.points.len() == self.points.capacity() {
                let mut k = 0;
                self.points.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.points.push(*r);
            }
        }
        self.seen += 1;
    }

    pub fn points(&self) -> &[T] {
        &self.points
    }

    /// Records offered so far.
    pub fn seen(&self) -> u64 {
        self.seen
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn record(t: f64, ee: [f64; 3], des: [f64; 3]) -> CycleRecord {
        CycleRecord {
            time_s: t,
            answered: true,
            ee_desired_m: des,
            ee_actual_m: ee,
            torso_position_m: [t * 0.1, 0.0, 0.37],
            forward_speed_planned_mps: 0.1,
            forward_speed_measured_mps: 0.1 + 0.01 * t,
            lateral_speed_mps: 0.0,
            pitch_rad: if t < 0.2 { 0.5 } else { 0.001 },
            roll_rad: -0.002,
            compute_us: 40.0 + t,
            mode: if t < 1.0 {
                CycleMode::Hard
            } else {
                CycleMode::Relaxed
            },
            joint_limit_violation: false,
            fallen: false,
            faults: 0,
        }
    }

    #[test]
    fn decimation_keeps_evenly_spaced_points_within_capacity() {
        let mut d = Decimated::new(100);
        for k in 0..100_000 {
            d.push(&record(k as f64, [0.0; 3], [0.0; 3]));
            assert!(d.points().len() <= 100);
        }
        let p = d.points();
        assert!(p.len() >= 50, "{}", p.len());
        assert_eq!(p[0].time_s, 0.0);
        let step = p[1].time_s - p[0].time_s;
        assert!(step.is_sign_positive() && step.fract() == 0.0);
        assert!(p.windows(2).all(|w| w[1].time_s - w[0].time_s == step));
        // The last point is within one stride of the end.
        assert!(99_999.0 - p[p.len() - 1].time_s < step);
        assert_eq!(d.seen(), 100_000);
    }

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
