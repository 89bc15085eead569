//! A kinematic plant: applies the planned accelerations exactly (eq. 7), for closed-loop tests
//! and for generating reach states without the simulator.

use shared_types::config::RobotConfig;
use shared_types::NQ;

use crate::planner::{CycleOutput, PlannerInput};

/// The paper's reach experiment: the EE goes to world x = 2.0 m, z = 0.8 m (y of its start).
pub const PAPER_REACH_X_M: f64 = 2.0;
/// See [`PAPER_REACH_X_M`].
pub const PAPER_REACH_Z_M: f64 = 0.8;

/// The paper's reach target for an EE that starts at `start_ee_m`.
pub fn paper_reach_target(start_ee_m: [f64; 3]) -> [f64; 3] {
    [PAPER_REACH_X_M, start_ee_m[1], PAPER_REACH_Z_M]
}

/// The start configuration of the experiments: torso at the world origin at its nominal height,
/// heading along +x, arm J1..J3 at the configured home posture.
pub fn home_configuration(robot: &RobotConfig) -> [f64; NQ] {
    [
        0.0,
        0.0,
        robot.nominal_height_m,
        0.0,
        robot.arm_home_rad[0],
        robot.arm_home_rad[1],
        robot.arm_home_rad[2],
    ]
}

/// The plant's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicPlant {
    pub time_s: f64,
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    dt_s: f64,
}

impl KinematicPlant {
    /// At rest at `q`, time zero.
    pub fn at_rest(q: [f64; NQ], dt_s: f64) -> Self {
        Self {
            time_s: 0.0,
            q,
            qd: [0.0; NQ],
            dt_s,
        }
    }

    /// What the planner sees.
    pub fn input(&self) -> PlannerInput {
        PlannerInput {
            time_s: self.time_s,
            q: self.q,
            qd: self.qd,
        }
    }

    /// Advances one period with the cycle's accelerations.
    pub fn apply(&mut self, out: &CycleOutput) {
        for i in 0..NQ {
            self.qd[i] += out.qdd[i] * self.dt_s;
            self.q[i] += self.qd[i] * self.dt_s;
        }
        self.time_s += self.dt_s;
    }
}
