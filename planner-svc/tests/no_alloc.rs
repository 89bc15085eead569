//! The planner cycle allocates nothing of its own: a counting global allocator watches reaches.
//!
//! With the default active-set backend a cycle allocates nothing at all. The only allocations
//! allowed are Clarabel's (the `clarabel` backend, or a solve the active-set solver hands over):
//! its `solve()` makes a small, bounded number of allocations per call (upstream behaviour, see
//! README "Real-time path"). The tests measure them per solve and fail if they grow beyond that
//! bound or if anything else allocates.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use planner_svc::plant::KinematicPlant;
use planner_svc::qp::active_set::ActiveSetSolver;
use planner_svc::qp::interior_point::ClarabelSolver;
use planner_svc::qp::solver::QpSolver;
use planner_svc::{Planner, StreamTarget, TaskRequest};
use shared_types::config::{Config, EeTaskMode, SolverBackend};
use shared_types::msg::{CycleMode, TaskKind};
use shared_types::NQ;

struct Counting;

// Per thread, so that tests running in parallel do not see each other's allocations.
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
}

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

fn reset() {
    ALLOCS.with(|c| c.set(0));
    BYTES.with(|c| c.set(0));
}

fn count(bytes: usize) {
    if COUNTING.with(|c| c.get()) {
        ALLOCS.with(|c| c.set(c.get() + 1));
        BYTES.with(|c| c.set(c.get() + bytes as u64));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations Clarabel 0.11's `solve()` makes per call on these problems (measured; the
/// README documents the figure). The test fails if that changes, so an upgrade is noticed.
const CLARABEL_ALLOCS_PER_SOLVE: f64 = 1.0;

/// What [`measure`] counted.
struct Counts {
    /// Mean allocations per solve.
    per_solve: f64,
    /// Mean bytes per allocation.
    bytes_each: f64,
    solves: u64,
    /// Largest number of allocations per solve in any single cycle.
    worst_cycle: f64,
    /// Allocations in cycles without a solve handed to Clarabel by the active-set backend.
    outside_fallbacks: u64,
    /// Solves handed to Clarabel.
    fallbacks: u64,
}

/// A planner of `backend` with a reach to `target` queued, and the plant at home.
fn reaching(
    backend: SolverBackend,
    target: [f64; 3],
    mode: EeTaskMode,
) -> (Planner, KinematicPlant) {
    let mut cfg = Config::default();
    cfg.planner.solver.backend = backend;
    let mut planner = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let q0 = tita_model::home_configuration(&cfg.robot);
    let plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: target,
            duration_s: 0.0,
            mode: Some(mode),
            sent_s: None,
            orientation: None,
        })
        .expect("task");
    (planner, plant)
}

fn measure(backend: SolverBackend, target: [f64; 3], mode: EeTaskMode, cycles: usize) -> Counts {
    let (mut planner, mut plant) = reaching(backend, target, mode);
    // Warm up (first cycles start the task).
    for _ in 0..100 {
        let o = planner.step(&plant.input()).expect("cycle");
        plant.apply(&o);
    }
    let mut solves = 0u64;
    let mut worst_cycle: f64 = 0.0;
    let mut outside_fallbacks = 0;
    let fallbacks_before = planner.counters().solver_fallbacks;
    reset();
    for _ in 0..cycles {
        let before = allocs();
        let cycle_fallbacks = planner.counters().solver_fallbacks;
        COUNTING.with(|c| c.set(true));
        let o = planner.step(&plant.input());
        COUNTING.with(|c| c.set(false));
        let o = o.expect("cycle");
        let n = match o.mode {
            CycleMode::Relaxed => 2,
            _ => 1,
        };
        solves += n;
        let this = allocs() - before;
        if planner.counters().solver_fallbacks == cycle_fallbacks {
            outside_fallbacks += this;
        }
        worst_cycle = worst_cycle.max(this as f64 / n as f64);
        plant.apply(&o);
    }
    let fallbacks = planner.counters().solver_fallbacks - fallbacks_before;
    let allocs = allocs() as f64;
    let bytes = BYTES.with(|c| c.get()) as f64;
    Counts {
        per_solve: allocs / solves as f64,
        bytes_each: bytes / allocs.max(1.0),
        solves,
        worst_cycle,
        outside_fallbacks,
        fallbacks,
    }
}

const SCENARIOS: [([f64; 3], EeTaskMode); 3] = [
    ([2.0, 0.0, 0.8], EeTaskMode::Auto),
    ([1.0, 0.0, 2.0], EeTaskMode::Auto),
    ([1.0, 1.0, 0.6], EeTaskMode::Soft),
];

/// The whole arm's planner (10 variables, orientation rows) allocates nothing per cycle either:
/// a tool-down reach, and one whose orientation lies beyond the wrist's range (relaxed cycles).
#[test]
fn whole_arm_planner_cycle_allocates_nothing() {
    use nalgebra::Rotation3;
    use planner_svc::orientation::OrientationMask;
    use planner_svc::planner::ToolOrientation;
    let cfg = Config::default();
    let down = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    for (target, expect_relaxed) in [([0.86, 0.0, 0.48], false), ([0.86, 0.0, 0.73], true)] {
        let mut planner = Planner::whole_arm(&cfg, tita_model::BUILTIN_URDF).expect("planner");
        let mut q0 = [0.0; planner_svc::qp::NQ_ARM];
        q0[..NQ].copy_from_slice(&tita_model::home_configuration(&cfg.robot));
        let mut plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
        planner
            .set_task(TaskRequest {
                id: 1,
                kind: TaskKind::Reach,
                target_m: target,
                duration_s: 3.0,
                mode: None,
                sent_s: None,
                orientation: Some(ToolOrientation {
                    rotation: down,
                    mask: OrientationMask::POINT,
                }),
            })
            .expect("task");
        for _ in 0..10 {
            let o = planner.step(&plant.input()).expect("cycle");
            plant.apply(&o);
        }
        reset();
        let mut relaxed = 0;
        for _ in 0..5000 {
            COUNTING.with(|c| c.set(true));
            let o = planner.step(&plant.input());
            COUNTING.with(|c| c.set(false));
            let o = o.expect("cycle");
            relaxed += (o.mode == CycleMode::Relaxed) as u32;
            plant.apply(&o);
        }
        println!(
            "whole arm {target:?}: {} allocations in 5000 cycles ({relaxed} relaxed, {} \
             handed to Clarabel)",
            allocs(),
            planner.counters().solver_fallbacks
        );
        assert_eq!(relaxed > 0, expect_relaxed, "{target:?}");
        assert_eq!(planner.counters().solver_fallbacks, 0, "{target:?}");
        assert_eq!(allocs(), 0, "{target:?}");
    }
}

/// The default backend: nothing allocates in a cycle, except inside Clarabel when the
/// active-set solver hands a solve over (counted; its allocations are bounded as below).
#[test]
fn active_set_planner_cycle_allocates_nothing() {
    for (target, mode) in SCENARIOS {
        let c = measure(SolverBackend::ActiveSet, target, mode, 5000);
        println!(
            "active-set {target:?} {mode:?}: {} allocations in {} solves, {} handed to Clarabel",
            c.per_solve * c.solves as f64,
            c.solves,
            c.fallbacks
        );
        assert_eq!(
            c.outside_fallbacks, 0,
            "{target:?} {mode:?}: allocations in cycles solved by the active-set solver"
        );
        assert!(
            c.per_solve * c.solves as f64 <= 2.0 * CLARABEL_ALLOCS_PER_SOLVE * c.fallbacks as f64,
            "{target:?} {mode:?}: more than Clarabel's allocations"
        );
    }
}

#[test]
fn clarabel_planner_cycle_allocates_only_inside_the_solver() {
    for (target, mode) in SCENARIOS {
        let c = measure(SolverBackend::Clarabel, target, mode, 5000);
        let (per_solve, bytes_each, solves, worst) =
            (c.per_solve, c.bytes_each, c.solves, c.worst_cycle);
        println!(
            "clarabel {target:?} {mode:?}: {per_solve:.5} allocations per solve (worst cycle \
             {worst}), {bytes_each:.0} B each, {solves} solves"
        );
        // Clarabel's one allocation per solve, plus a rare second one on some of its exits
        // (seen on infeasible hard problems before the relaxed retry): bounded by 2 per solve.
        assert!(
            per_solve <= CLARABEL_ALLOCS_PER_SOLVE * 1.001,
            "{target:?} {mode:?}: {per_solve} allocations per solve"
        );
        assert!(
            worst <= 2.0 * CLARABEL_ALLOCS_PER_SOLVE,
            "worst cycle {worst}"
        );
        assert!(
            bytes_each <= 1024.0,
            "allocations stay small: {bytes_each} B"
        );
    }
}

fn test_problem() -> (
    planner_svc::qp::problem::DenseQp,
    planner_svc::qp::problem::Pattern,
    planner_svc::qp::problem::Pattern,
) {
    let (mut qp, p, a) = planner_svc::qp::hard_structure();
    for i in 0..qp.n() {
        qp.p[(i, i)] = 1.0;
        qp.c[i] = 0.1 * i as f64;
    }
    for k in 0..3 {
        qp.a[(k, k)] = 1.0;
    }
    for row in 4..qp.m() {
        qp.b[row] = 1.0;
    }
    (qp, p, a)
}

/// The same count for Clarabel's `solve()` alone, through the planner's solver wrapper: the
/// planner's allocations are exactly the solver's.
#[test]
fn clarabel_solve_alone_makes_the_same_allocations() {
    let cfg = Config::default();
    let (mut qp, p, a) = test_problem();
    let mut solver = ClarabelSolver::new(&qp, p, a, &cfg.planner.solver).expect("solver");
    for _ in 0..10 {
        solver.solve(&qp).expect("solve");
    }
    reset();
    let n = 1000;
    for k in 0..n {
        qp.b[0] = 0.001 * k as f64;
        COUNTING.with(|c| c.set(true));
        let r = solver.solve(&qp);
        COUNTING.with(|c| c.set(false));
        assert!(r.expect("solve").outcome.is_success());
    }
    let per_solve = allocs() as f64 / n as f64;
    println!("Clarabel solve(): {per_solve:.3} allocations per call");
    assert_eq!(per_solve, CLARABEL_ALLOCS_PER_SOLVE);
}

/// The active-set solver alone allocates nothing, over problems with bounds coming and going.
#[test]
fn active_set_solve_alone_allocates_nothing() {
    let cfg = Config::default();
    let (mut qp, _, _) = test_problem();
    let mut solver = ActiveSetSolver::<NQ>::new(&qp, &cfg.planner.solver).expect("solver");
    reset();
    let n = 1000;
    for k in 0..n {
        // Pull x0 across its bound (row 4: x0 <= 1) back and forth.
        qp.c[0] = -2.0 * (k as f64 * 0.01).sin();
        COUNTING.with(|c| c.set(true));
        let r = solver.solve(&qp);
        COUNTING.with(|c| c.set(false));
        assert!(r.expect("solve").outcome.is_success());
    }
    assert_eq!(allocs(), 0);
}

/// The QP dump's capture on the real-time path copies into the preallocated pool: no
/// allocation, also when the pool has run dry (the cycle is dropped and counted).
#[test]
fn qp_dump_capture_allocates_nothing() {
    let (mut planner, mut plant) =
        reaching(SolverBackend::ActiveSet, [1.0, 0.0, 2.0], EeTaskMode::Auto);
    let (mut sender, mut receiver) = planner_svc::qp::dump::dump_queue(8);
    let mut written = Vec::with_capacity(64);
    for cycle in 1..=40u64 {
        let o = planner.step(&plant.input()).expect("cycle");
        plant.apply(&o);
        reset();
        COUNTING.with(|c| c.set(true));
        sender.capture(|slot| planner.copy_last_problems(cycle, slot));
        COUNTING.with(|c| c.set(false));
        assert_eq!(allocs(), 0, "capture of cycle {cycle} allocated");
        // The writer keeps up with every other cycle only: the pool runs dry.
        if cycle % 2 == 0 {
            receiver
                .take(|c| {
                    written.extend(c.records());
                    Ok::<(), ()>(())
                })
                .expect("take");
        }
    }
    assert!(sender.dropped() > 0, "the pool never ran dry");
    assert_eq!(sender.captured() + sender.dropped(), 40);
    // What was captured is what the planner solved.
    assert!(written.iter().all(|r| r.status == "solved"));
}

/// Following a stream allocates nothing: the targets handed over between cycles, the
/// tracker's cycles, its stop when the stream falls silent and the trajectory onto the last
/// target.
#[test]
fn a_streamed_target_allocates_nothing() {
    let cfg = Config::default();
    let mut planner = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let q0 = tita_model::home_configuration(&cfg.robot);
    let mut plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
    let ee0 = planner.kinematics().ee_position(&q0);
    let target = |k: usize| {
        let a = k as f64 * 0.002;
        [
            ee0.x + 0.1 * a.sin(),
            ee0.y + 0.05 * a,
            ee0.z + 0.05 * (1.0 - a.cos()),
        ]
    };
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Track,
            target_m: target(0),
            duration_s: 0.0,
            mode: None,
            sent_s: None,
            orientation: None,
        })
        .expect("task");
    for _ in 0..10 {
        let o = planner.step(&plant.input()).expect("cycle");
        plant.apply(&o);
    }
    reset();
    let fallbacks_before = planner.counters().solver_fallbacks;
    for k in 0..4000 {
        COUNTING.with(|c| c.set(true));
        // Streamed at 50 Hz for 2 s, silent for 1 s, then the last target.
        if k % 20 == 0 && k < 2000 {
            planner
                .stream_target(StreamTarget {
                    target_m: target(k),
                    sent_s: Some(k as f64 * 1e-3),
                    last: false,
                    orientation: None,
                })
                .expect("target");
        }
        if k == 3000 {
            planner
                .stream_target(StreamTarget {
                    target_m: target(3000),
                    sent_s: Some(3.0),
                    last: true,
                    orientation: None,
                })
                .expect("last");
        }
        let o = planner.step(&plant.input());
        COUNTING.with(|c| c.set(false));
        plant.apply(&o.expect("cycle"));
        if k == 2500 {
            assert!(planner.stream_silent());
        }
    }
    assert_eq!(planner.counters().solver_fallbacks, fallbacks_before);
    assert_eq!(allocs(), 0, "allocations while following a stream");
}

/// The planner node's cycle, as the service runs it (references, corrections, limits, status),
/// allocates nothing either, for the paper's problem and for the whole arm's with a tool-down
/// task: the robot follows each command exactly (its state is the command's references).
#[test]
fn the_node_cycle_allocates_nothing_for_either_problem() {
    use planner_svc::node::Answer;
    use planner_svc::PlannerNode;
    use shared_types::clock::NoClock;
    use shared_types::config::PlannerProblem;
    use shared_types::msg::{Header, PlannerStatus, RobotState, Task, WholeBodyCommand};
    for problem in [PlannerProblem::Paper, PlannerProblem::WholeArm] {
        let mut cfg = Config::default();
        cfg.planner.problem = problem;
        let mut node = PlannerNode::new(&cfg, tita_model::BUILTIN_URDF).expect("node");
        let home = tita_model::home_configuration(&cfg.robot);
        let mut state = RobotState {
            torso_position_m: [home[0], home[1], home[2]],
            torso_rpy_rad: [0.0, 0.0, home[3]],
            ..RobotState::default()
        };
        state.arm_q_rad[..3].copy_from_slice(&home[4..]);
        state.arm_q_rad[3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
        let mut task = Task {
            task_id: 1,
            kind: TaskKind::Reach as u32,
            target_m: [0.86, 0.0, 0.48],
            duration_s: 2.0,
            ..Task::default()
        };
        if problem == PlannerProblem::WholeArm {
            task.orientation_xyzw = [1.0, 0.0, 0.0, 0.0];
            task.orientation_mask = 3;
        }
        node.on_task(&task).expect("task");
        let (mut command, mut status) = (WholeBodyCommand::default(), PlannerStatus::default());
        let dt = cfg.timing.dt_s;
        let mut step = |k: u64, count: bool| {
            state.header = Header::new(k, 0);
            state.time_s = k as f64 * dt;
            COUNTING.with(|c| c.set(count));
            let a = node.on_state(&state, 0, &NoClock, &mut command, &mut status);
            COUNTING.with(|c| c.set(false));
            assert_eq!(a.expect("cycle"), Answer::Answered);
            let q = &command.q;
            state.torso_position_m = [q[0], q[1], q[2]];
            state.torso_rpy_rad[2] = q[3];
            state.torso_velocity_mps = [command.qd[0], command.qd[1], command.qd[2]];
            state.torso_angular_velocity_radps[2] = command.qd[3];
            state.arm_q_rad = command.arm_q_rad;
            state.arm_qd_radps = command.arm_qd_radps;
        };
        for k in 1..=10 {
            step(k, false);
        }
        reset();
        for k in 11..=3000 {
            step(k, true);
        }
        println!("{problem:?}: {} allocations in 2990 node cycles", allocs());
        assert_eq!(allocs(), 0, "{problem:?}");
        assert!(status.progress >= 1.0, "{problem:?}: the reach ended");
        if problem == PlannerProblem::WholeArm {
            assert!(
                status.task_orientation_error_rad < 1e-3,
                "{}",
                status.task_orientation_error_rad
            );
        }
    }
}
