//! A kinematic plant: applies the planned accelerations exactly (eq. 7), for closed-loop tests,
//! benchmarks and `tita jitter qp`, which time the planner without a simulator.

use shared_types::clock::MonotonicClock;
use shared_types::config::RobotConfig;
use shared_types::msg::TaskKind;
use shared_types::NQ;
use tita_model::home_configuration;
use tita_model::pose::Tilt;

use nalgebra::Rotation3;

use crate::orientation::OrientationMask;
use crate::planner::{
    CycleOutput, Planner, PlannerError, PlannerInput, TaskRequest, ToolOrientation,
};
use crate::qp::N_DIR;
use crate::reach::paper_reach_target;

/// The plant's state over `N` coordinates (the paper's 7 or the whole arm's 10); its torso
/// stays level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicPlant<const N: usize = NQ> {
    pub time_s: f64,
    pub q: [f64; N],
    pub qd: [f64; N],
    dt_s: f64,
}

impl<const N: usize> KinematicPlant<N> {
    /// At rest at `q`, time zero.
    pub fn at_rest(q: [f64; N], dt_s: f64) -> Self {
        Self {
            time_s: 0.0,
            q,
            qd: [0.0; N],
            dt_s,
        }
    }

    /// What the planner sees.
    pub fn input(&self) -> PlannerInput<N> {
        PlannerInput {
            time_s: self.time_s,
            q: self.q,
            qd: self.qd,
            tilt: Tilt::default(),
        }
    }

    /// Advances one period with the cycle's accelerations.
    pub fn apply<const D: usize>(&mut self, out: &CycleOutput<N, D>) {
        for i in 0..N {
            self.qd[i] += out.qdd[i] * self.dt_s;
            self.q[i] += self.qd[i] * self.dt_s;
        }
        self.time_s += self.dt_s;
    }
}

/// The paper's reach driven by the kinematic plant and restarted from the home configuration
/// every `reach_cycles` cycles, so that a long measurement covers the moving, braking and
/// holding phases over and over instead of timing a robot at rest (benchmarks, `tita jitter`).
///
/// With the whole arm's planner the reach is 6-D: the paper's target, the tool level and
/// pointing ahead (its z axis along world x, the whole orientation held).
#[derive(Debug)]
pub struct RepeatedReach<const N: usize = NQ, const D: usize = N_DIR> {
    planner: Planner<N, D>,
    plant: KinematicPlant<N>,
    q0: [f64; N],
    task: TaskRequest,
    reach_cycles: u64,
    cycle: u64,
    last_qdd: [f64; N],
}

impl<const N: usize, const D: usize> RepeatedReach<N, D> {
    /// Reaches of `reach_s` seconds of plant time each, from [`home_configuration`] (J4..J6 at
    /// their hold).
    pub fn new(planner: Planner<N, D>, robot: &RobotConfig, dt_s: f64, reach_s: f64) -> Self {
        let home = home_configuration(robot);
        let start_ee_m: [f64; 3] = planner.kinematics().ee_position(&home).into();
        let q0: [f64; N] = std::array::from_fn(|i| {
            home.get(i)
                .copied()
                .unwrap_or_else(|| robot.arm_hold_j456_rad[i - NQ])
        });
        let orientation = Planner::<N, D>::PLANS_ORIENTATION.then(|| ToolOrientation {
            rotation: Rotation3::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            mask: OrientationMask::ALL,
        });
        let task = TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: paper_reach_target(start_ee_m),
            duration_s: 0.0,
            mode: None,
            sent_s: None,
            orientation,
        };
        Self {
            planner,
            plant: KinematicPlant::at_rest(q0, dt_s),
            q0,
            task,
            reach_cycles: ((reach_s / dt_s).round() as u64).max(1),
            cycle: 0,
            last_qdd: [0.0; N],
        }
    }

    /// One planner cycle from the plant's state (solves timed with `clock`); the plant then
    /// advances by its output.
    pub fn step(&mut self, clock: &dyn MonotonicClock) -> Result<CycleOutput<N, D>, PlannerError> {
        if self.cycle.is_multiple_of(self.reach_cycles) {
            self.plant = KinematicPlant::at_rest(self.q0, self.plant.dt_s);
            self.planner.set_previous_accel([0.0; N]);
            self.planner.set_task(self.task)?;
        }
        self.cycle += 1;
        let out = self.planner.step_timed(&self.plant.input(), clock)?;
        self.plant.apply(&out);
        self.last_qdd = out.qdd;
        Ok(out)
    }

    pub fn planner(&self) -> &Planner<N, D> {
        &self.planner
    }

    pub fn plant(&self) -> &KinematicPlant<N> {
        &self.plant
    }

    /// The reach task.
    pub fn task(&self) -> &TaskRequest {
        &self.task
    }

    /// The last cycle's accelerations (q̈_pre of the next cycle).
    pub fn last_qdd(&self) -> [f64; N] {
        self.last_qdd
    }
}
