//! A kinematic plant: applies the planned accelerations exactly (eq. 7), for closed-loop tests
//! and for generating reach states without the simulator.

use shared_types::NQ;

use crate::planner::{CycleOutput, PlannerInput};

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
