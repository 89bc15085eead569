//! The planner cycle and its parts, on the state of a paper reach 2 s in (torso and arm
//! moving, bounds active), so that no part is timed on a trivial robot at rest.
//!
//! `cargo bench -p planner-svc --bench planner` (or `scripts/bench.sh` for every benchmark and
//! the README table). Groups:
//! * `kinematics/evaluate`: EE position, Jacobian and J̇q̇ (eq. 1-3).
//! * `qp/build_hard`: the per-direction bounds and the hard problem (`direction_bounds` +
//!   `fill_hard`).
//! * `qp/solve_hard`: one Clarabel solve (`QpSolver::solve`) of the hard problem of the
//!   planner's last cycle.
//! * `planner/cycle`: the whole cycle (`Planner::step`) along repeated reaches.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use planner_svc::plant::KinematicPlant;
use planner_svc::qp::solver::QpSolver;
use planner_svc::qp::{hard_structure, CycleState, Formulation};
use planner_svc::trajectory::{ee_reference, MinimumJerk};
use planner_svc::{Planner, TaskRequest};
use shared_types::config::Config;
use shared_types::model::BUILTIN_URDF;
use shared_types::msg::TaskKind;
use shared_types::NQ;

/// Cycles of a reach before the plant restarts (10 s at 1 ms).
const REACH_CYCLES: u64 = 10_000;
/// Where in the reach the parts are timed (2 s in).
const MID_REACH_CYCLES: u64 = 2_000;

struct Reach {
    planner: Planner,
    plant: KinematicPlant,
    q0: [f64; NQ],
    task: TaskRequest,
    dt_s: f64,
    k: u64,
    /// The last cycle's accelerations (q̈_pre of the next one).
    qdd: [f64; NQ],
}

impl Reach {
    fn new(cfg: &Config) -> Self {
        let planner = Planner::new(cfg, BUILTIN_URDF).expect("planner");
        let q0 = planner_svc::plant::home_configuration(&cfg.robot);
        let start_ee_m: [f64; 3] = planner.kinematics().ee_position(&q0).into();
        let task = TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: planner_svc::plant::paper_reach_target(start_ee_m),
            duration_s: 0.0,
            mode: None,
        };
        let dt_s = cfg.timing.dt_s;
        Self {
            planner,
            plant: KinematicPlant::at_rest(q0, dt_s),
            q0,
            task,
            dt_s,
            k: 0,
            qdd: [0.0; NQ],
        }
    }

    fn step(&mut self) {
        if self.k.is_multiple_of(REACH_CYCLES) {
            self.plant = KinematicPlant::at_rest(self.q0, self.dt_s);
            self.planner.set_previous_accel([0.0; NQ]);
            self.planner.set_task(self.task).expect("task");
        }
        self.k += 1;
        let out = self
            .planner
            .step(black_box(&self.plant.input()))
            .expect("cycle");
        self.plant.apply(&out);
        self.qdd = out.qdd;
    }
}

fn bench(c: &mut Criterion) {
    let cfg = Config::default();
    let mut reach = Reach::new(&cfg);
    for _ in 0..MID_REACH_CYCLES {
        reach.step();
    }
    let input = reach.plant.input();
    let state = CycleState {
        q: input.q,
        qd: input.qd,
        qdd_prev: reach.qdd,
    };
    let kin = reach.planner.kinematics().clone();
    let ee = kin.evaluate(&input.q, &input.qd);
    let params = reach.planner.params().clone();
    // The reference of a minimum-jerk trajectory from here to the target, 1 s in.
    let trajectory = MinimumJerk::new(ee.position_m, Vector3::from(reach.task.target_m), 6.0);
    let accel_ref = ee_reference(
        &trajectory.sample(1.0),
        &ee.position_m,
        &ee.velocity_mps,
        &params.gains,
    );
    let formulation = Formulation::new(params.qp.clone());
    let (mut qp, p_pattern, a_pattern) = hard_structure();

    let mut g = c.benchmark_group("kinematics");
    g.bench_function("evaluate", |b| {
        b.iter(|| kin.evaluate(black_box(&input.q), black_box(&input.qd)))
    });
    g.finish();

    let mut g = c.benchmark_group("qp");
    g.bench_function("build_hard", |b| {
        b.iter(|| {
            let bounds = formulation.direction_bounds(black_box(&state));
            formulation.fill_hard(&state, &ee, &accel_ref, &bounds, &mut qp);
        })
    });
    // The solve is timed on the hard problem the planner itself built in its last cycle (its
    // own reference and q̈_pre), not on the synthetic one above.
    let qp = reach.planner.last_problems()[0].0.clone();
    let mut solver = QpSolver::new(&qp, p_pattern, a_pattern, &cfg.planner.solver).expect("solver");
    let report = solver.solve(&qp).expect("solve");
    assert!(report.outcome.is_success(), "{:?}", report.outcome);
    g.bench_function("solve_hard", |b| {
        b.iter(|| solver.solve(black_box(&qp)).expect("solve"))
    });
    g.finish();

    let mut g = c.benchmark_group("planner");
    g.bench_function("cycle", |b| b.iter(|| reach.step()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
