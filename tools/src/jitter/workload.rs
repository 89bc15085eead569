//! The work a measured planner cycle does: the paper's reach, driven by the kinematic plant and
//! restarted every 10 s of plant time, so that a long run covers the moving, braking and holding
//! phases over and over instead of timing a robot at rest.

use std::path::Path;

use anyhow::Result;
use planner_svc::plant::KinematicPlant;
use planner_svc::{CycleOutput, MonotonicClock, Planner, TaskRequest};
use shared_types::config::Config;
use shared_types::ipc::monotonic_ns;
use shared_types::msg::TaskKind;
use shared_types::NQ;

/// Plant time of one reach before the plant and the task restart, s.
const REACH_S: f64 = 10.0;

/// `CLOCK_MONOTONIC` as the planner's clock: the clock of the deadlines and the IPC stamps.
pub struct Monotonic;

impl MonotonicClock for Monotonic {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// A planner and the kinematic plant it drives through repeated paper reaches.
pub struct ReachWorkload {
    planner: Planner,
    plant: KinematicPlant,
    q0: [f64; NQ],
    dt_s: f64,
    reach: TaskRequest,
    reach_cycles: u64,
    cycle: u64,
}

impl ReachWorkload {
    /// Builds the planner of the configuration (`config` overlays the defaults). Allocates:
    /// call it before measuring.
    pub fn new(config: Option<&Path>) -> Result<Self> {
        let cfg = Config::load(config)?;
        let urdf = shared_types::model::urdf_text(cfg.model.urdf_path())?;
        let planner = Planner::new(&cfg, &urdf)?;
        let q0 = planner_svc::plant::home_configuration(&cfg.robot);
        let start_ee_m: [f64; 3] = planner.kinematics().ee_position(&q0).into();
        let reach = TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: planner_svc::plant::paper_reach_target(start_ee_m),
            duration_s: 0.0,
            mode: None,
        };
        let dt_s = cfg.timing.dt_s;
        Ok(Self {
            planner,
            plant: KinematicPlant::at_rest(q0, dt_s),
            q0,
            dt_s,
            reach,
            reach_cycles: ((REACH_S / dt_s).round() as u64).max(1),
            cycle: 0,
        })
    }

    /// One planner cycle from the plant's state; the plant then advances by its output.
    /// Returns the output and the time of the planner's step alone, ns.
    pub fn cycle(&mut self) -> Result<(CycleOutput, u64)> {
        if self.cycle.is_multiple_of(self.reach_cycles) {
            self.plant = KinematicPlant::at_rest(self.q0, self.dt_s);
            self.planner.set_previous_accel([0.0; NQ]);
            self.planner.set_task(self.reach)?;
        }
        self.cycle += 1;
        let input = self.plant.input();
        let t0 = monotonic_ns();
        let out = self.planner.step_timed(&input, &Monotonic)?;
        let step_ns = monotonic_ns().saturating_sub(t0);
        self.plant.apply(&out);
        Ok((out, step_ns))
    }
}
