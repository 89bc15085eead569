//! The work a measured planner cycle does: the paper's reach, driven by the kinematic plant and
//! restarted every 10 s of plant time, so that a long run covers the moving, braking and holding
//! phases over and over instead of timing a robot at rest. With `--problem whole-arm`, the
//! whole arm's planner (10 variables) on the same reach, the tool held level and pointing ahead.

use std::path::Path;

use anyhow::Result;
use clap::{Args, ValueEnum};
use planner_svc::plant::RepeatedReach;
use planner_svc::qp::{NQ_ARM, N_DIR_ARM};
use planner_svc::Planner;
use shared_types::config::Config;
use shared_types::msg::CycleMode;
use tita_ipc::{monotonic_ns, SystemClock};

/// Plant time of one reach before the plant and the task restart, s.
const REACH_S: f64 = 10.0;

/// Which planner problem the workload runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Problem {
    /// The paper's: 7 variables (torso x, y, z, yaw, J1..J3), the tool's position.
    Paper,
    /// The whole arm's: 10 variables (J1..J6), the tool's position and orientation.
    WholeArm,
}

/// `--problem`.
#[derive(Debug, Args)]
pub struct ProblemArgs {
    /// The planner problem to time.
    #[arg(long, value_enum, default_value_t = Problem::Paper)]
    problem: Problem,
}

impl ProblemArgs {
    /// The problem's name as the command line spells it.
    pub fn name(&self) -> &'static str {
        match self.problem {
            Problem::Paper => "paper",
            Problem::WholeArm => "whole-arm",
        }
    }
}

/// What the measurement keeps of a cycle.
#[derive(Debug, Clone, Copy)]
pub struct CycleSummary {
    pub mode: CycleMode,
    pub solve_ns: u64,
    pub iterations: u32,
}

/// A planner and the kinematic plant it drives through repeated reaches.
pub enum ReachWorkload {
    Paper(Box<RepeatedReach>),
    WholeArm(Box<RepeatedReach<NQ_ARM, N_DIR_ARM>>),
}

impl ReachWorkload {
    /// Builds the planner of the configuration (`config` overlays the defaults). Allocates:
    /// call it before measuring.
    pub fn new(config: Option<&Path>, problem: &ProblemArgs) -> Result<Self> {
        let cfg = Config::load(config)?;
        let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
        let (robot, dt) = (&cfg.robot, cfg.timing.dt_s);
        Ok(match problem.problem {
            Problem::Paper => Self::Paper(Box::new(RepeatedReach::new(
                Planner::new(&cfg, &urdf)?,
                robot,
                dt,
                REACH_S,
            ))),
            Problem::WholeArm => Self::WholeArm(Box::new(RepeatedReach::new(
                Planner::whole_arm(&cfg, &urdf)?,
                robot,
                dt,
                REACH_S,
            ))),
        })
    }

    /// Solves the active-set backend handed to Clarabel so far.
    pub fn solver_fallbacks(&self) -> u64 {
        match self {
            Self::Paper(r) => r.planner().counters().solver_fallbacks,
            Self::WholeArm(r) => r.planner().counters().solver_fallbacks,
        }
    }

    /// One planner cycle from the plant's state; the plant then advances by its output.
    /// Returns what the cycle did and its time, ns.
    pub fn cycle(&mut self) -> Result<(CycleSummary, u64)> {
        let t0 = monotonic_ns();
        let summary = match self {
            Self::Paper(r) => {
                let o = r.step(&SystemClock)?;
                (o.mode, o.solve_ns, o.iterations)
            }
            Self::WholeArm(r) => {
                let o = r.step(&SystemClock)?;
                (o.mode, o.solve_ns, o.iterations)
            }
        };
        let step_ns = monotonic_ns().saturating_sub(t0);
        let (mode, solve_ns, iterations) = summary;
        Ok((
            CycleSummary {
                mode,
                solve_ns,
                iterations,
            },
            step_ns,
        ))
    }
}
