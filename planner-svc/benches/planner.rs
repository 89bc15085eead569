//! The planner cycle and its parts, on the state of a paper reach 2 s in (torso and arm
//! moving, bounds active), so that no part is timed on a trivial robot at rest.
//!
//! `cargo bench -p planner-svc --bench planner` (or `scripts/bench.sh` for every benchmark and
//! the README table). Groups:
//! * `kinematics/evaluate`: EE position, Jacobian and J̇q̇ (eq. 1-3).
//! * `qp/build_hard`: the per-direction bounds and the hard problem (`direction_bounds` +
//!   `fill_hard`).
//! * `qp/solve_hard`: one Clarabel solve (`ClarabelSolver`) of the hard problem of the
//!   planner's last cycle.
//! * `qp/solve_hard_active_set`: the same problem with the dense active-set solver.
//! * `planner/cycle`: the whole cycle (`Planner::step`) along repeated reaches.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use planner_svc::plant::RepeatedReach;
use planner_svc::qp::active_set::ActiveSetSolver;
use planner_svc::qp::interior_point::ClarabelSolver;
use planner_svc::qp::solver::QpSolver;
use planner_svc::qp::{hard_structure, CycleState, Formulation, ToolTask};
use planner_svc::trajectory::{ee_reference, MinimumJerk};
use planner_svc::Planner;
use shared_types::clock::NoClock;
use shared_types::config::Config;
use shared_types::NQ;
use tita_model::BUILTIN_URDF;

/// Plant time of a reach before the plant restarts, s.
const REACH_S: f64 = 10.0;
/// Where in the reach the parts are timed (2 s in).
const MID_REACH_CYCLES: u64 = 2_000;

fn bench(c: &mut Criterion) {
    let cfg = Config::default();
    let planner = Planner::new(&cfg, BUILTIN_URDF).expect("planner");
    let mut reach = RepeatedReach::new(planner, &cfg.robot, cfg.timing.dt_s, REACH_S);
    let step = |reach: &mut RepeatedReach| {
        black_box(reach.step(&NoClock).expect("cycle"));
    };
    for _ in 0..MID_REACH_CYCLES {
        step(&mut reach);
    }
    let input = reach.plant().input();
    let state = CycleState {
        q: input.q,
        qd: input.qd,
        qdd_prev: reach.last_qdd(),
    };
    let kin = reach.planner().kinematics().clone();
    let ee = kin.evaluate(&input.q, &input.qd);
    let params = reach.planner().params().clone();
    // The reference of a minimum-jerk trajectory from here to the target, 1 s in.
    let trajectory = MinimumJerk::new(ee.position_m, Vector3::from(reach.task().target_m), 6.0);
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
            let task = ToolTask::position(&ee.jacobian, &ee.jdot_qd, &accel_ref);
            formulation.fill_hard(&state, &task, &bounds, &mut qp);
        })
    });
    // The solve is timed on the hard problem the planner itself built in its last cycle (its
    // own reference and q̈_pre), not on the synthetic one above.
    let qp = reach.planner().last_problems()[0].0.clone();
    let mut solver =
        ClarabelSolver::new(&qp, p_pattern, a_pattern, &cfg.planner.solver).expect("solver");
    let report = solver.solve(&qp).expect("solve");
    assert!(report.outcome.is_success(), "{:?}", report.outcome);
    g.bench_function("solve_hard", |b| {
        b.iter(|| solver.solve(black_box(&qp)).expect("solve"))
    });
    let mut active_set = ActiveSetSolver::<NQ>::new(&qp, &cfg.planner.solver).expect("solver");
    let report = active_set.solve(&qp).expect("solve");
    assert!(report.outcome.is_success(), "{:?}", report.outcome);
    g.bench_function("solve_hard_active_set", |b| {
        b.iter(|| active_set.solve(black_box(&qp)).expect("solve"))
    });
    g.finish();

    let mut g = c.benchmark_group("planner");
    g.bench_function("cycle", |b| b.iter(|| step(&mut reach)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
