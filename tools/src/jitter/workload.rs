//! The work a measured planner cycle does: the paper's reach, driven by the kinematic plant and
//! restarted every 10 s of plant time, so that a long run covers the moving, braking and holding
//! phases over and over instead of timing a robot at rest.

use std::path::Path;

use anyhow::Result;
use planner_svc::plant::RepeatedReach;
use planner_svc::{CycleOutput, Planner};
use shared_types::config::Config;
use tita_ipc::{monotonic_ns, SystemClock};

/// Plant time of one reach before the plant and the task restart, s.
const REACH_S: f64 = 10.0;

/// A planner and the kinematic plant it drives through repeated paper reaches.
pub struct ReachWorkload {
    reach: RepeatedReach,
}

impl ReachWorkload {
    /// Builds the planner of the configuration (`config` overlays the defaults). Allocates:
    /// call it before measuring.
    pub fn new(config: Option<&Path>) -> Result<Self> {
        let cfg = Config::load(config)?;
        let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
        let planner = Planner::new(&cfg, &urdf)?;
        Ok(Self {
            reach: RepeatedReach::new(planner, &cfg.robot, cfg.timing.dt_s, REACH_S),
        })
    }

    /// Solves the active-set backend handed to Clarabel so far.
    pub fn solver_fallbacks(&self) -> u64 {
        self.reach.planner().counters().solver_fallbacks
    }

    /// One planner cycle from the plant's state; the plant then advances by its output.
    /// Returns the output and the time of the cycle, ns.
    pub fn cycle(&mut self) -> Result<(CycleOutput, u64)> {
        let t0 = monotonic_ns();
        let out = self.reach.step(&SystemClock)?;
        let step_ns = monotonic_ns().saturating_sub(t0);
        Ok((out, step_ns))
    }
}
