//! One target of a sweep, run in lockstep in one process (planner node → robot-side driver →
//! simulator, [`lockstep::OneProcess`]) and judged as `tita run` judges a run.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use shared_types::config::Config;
use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};
use shared_types::msg::{TaskKind, TaskMode};
use tita_model::JointRange;

use super::row::Row;
use crate::cycles::record;
use crate::run::report::{
    Ending, PlannerCounters, Problem, RobotSideSummary, RobotSummary, RunContext, RunEnd, RunStats,
};
use crate::run::scenario::reach_task;

/// What a worker is asked to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    pub index: u64,
    /// The `--set` value (empty without `--set`).
    pub value: String,
    pub target_m: [f64; 3],
    /// Simulated time after the task's first cycle, s.
    pub duration_s: f64,
}

/// The robot a worker runs its jobs on: one configuration and the URDF it names.
pub struct Bench {
    cfg: Config,
    urdf: String,
    leg_ranges: Vec<(usize, JointRange)>,
    arm_ranges: Vec<(usize, JointRange)>,
}

impl Bench {
    pub fn new(cfg: Config) -> Result<Self> {
        let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
        let tree = tita_model::JointTree::from_urdf_str(&urdf)?;
        Ok(Self {
            leg_ranges: tree.ranges_of(&LEG_JOINTS),
            arm_ranges: tree.ranges_of(&ARM_JOINTS),
            cfg,
            urdf,
        })
    }

    /// Runs `job` and judges it: the row of its report, or of why it could not run.
    pub fn run(&self, job: &Job) -> Row {
        match self.judge(job) {
            Ok(row) => row,
            Err(e) => Row::failed(job, &format!("could not run: {e:#}")),
        }
    }

    fn judge(&self, job: &Job) -> Result<Row> {
        let cfg = &self.cfg;
        let mode = TaskMode::from(cfg.planner.mode);
        let task = reach_task(1, TaskKind::Reach, job.target_m, mode);
        let ctx = RunContext::new(
            cfg,
            "reach",
            "lockstep",
            &format!("{mode:?}").to_lowercase(),
            Some(job.target_m),
            cfg.sim.watchdog_timeout_s,
        );
        let mut stats = RunStats::new(&ctx)?;
        let mut one = lockstep::OneProcess::new(cfg, &self.urdf, &task)?;
        // The task's first cycle, then one per period, as `tita run` counts them.
        let periods = (job.duration_s / cfg.timing.dt_s).round() as u64 + 1;
        let mut problems = Vec::new();
        let mut ending = Ending::Completed;
        for _ in 0..periods {
            match one.period() {
                Ok(Some(step)) => stats.add(&record(
                    &step.state,
                    Some(&step.status),
                    step.command.forward_speed_mps,
                    &self.leg_ranges,
                    &self.arm_ranges,
                )),
                Ok(None) => {}
                Err(e) => {
                    let mut text =
                        format!("the loop stopped at {:.3} s: {e}", one.robot_state().time_s);
                    let mut source = std::error::Error::source(&e);
                    while let Some(s) = source {
                        text.push_str(&format!(": {s}"));
                        source = s.source();
                    }
                    problems.push(Problem::failing(text));
                    ending = Ending::Cut;
                    break;
                }
            }
        }
        let last = one.robot_state();
        let summary = stats.finish(&RunEnd {
            wall_time_s: 0.0,
            robot: RobotSummary::from_state(&last),
            planner: PlannerCounters::from_status(one.status()),
            problems,
            ending,
            qp_dump: None,
            robot_side: RobotSideSummary {
                kind: "sim".into(),
                services: Vec::new(),
                emulator: None,
                bridge: None,
            },
            recording: None,
            tasks: Vec::new(),
            steps: Vec::new(),
        })?;
        Ok(Row::from_summary(job, &summary))
    }
}
