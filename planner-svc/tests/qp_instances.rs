//! The active-set solver against mathematics and against Clarabel, on the planner's own QPs.
//!
//! Instances: every QP the planner solves while it drives the kinematic plant through the reach,
//! a side target, an unreachable target (`auto`: infeasible hard cycles and relaxed ones; `hard`)
//! and `stand`, plus instances made infeasible by construction. On each:
//!
//! * a solution of the active-set solver satisfies the KKT conditions, evaluated here from the
//!   planner's dense problem data (stationarity, primal feasibility per row, multiplier signs,
//!   complementarity) to 1e-9;
//! * Clarabel at tight tolerances finds the same point and objective;
//! * the infeasibility verdicts of the two solvers agree (both ways), and every constructed
//!   infeasible instance is found infeasible by both.
//!
//! Nothing is asserted about how many instances of a kind the workload happens to contain
//! (infeasible, with active bounds, ...): those counts depend on floating-point details; they are
//! printed for the record.

use std::collections::BTreeMap;

use clarabel::solver::DefaultSettingsBuilder;
use nalgebra::DVector;
use planner_svc::plant::KinematicPlant;
use planner_svc::qp::active_set::{ActiveSetOutcome, ActiveSetSolver};
use planner_svc::qp::interior_point::ClarabelSolver;
use planner_svc::qp::problem::{DenseQp, Pattern};
use planner_svc::qp::record::{QpKind, QpRecord};
use planner_svc::qp::solver::QpSolver;
use planner_svc::qp::{hard_structure, soft_structure, HARD_FIRST_BOUND, N_DIR};
use planner_svc::reach::paper_reach_target;
use planner_svc::{Planner, TaskRequest};
use shared_types::config::{Config, EeTaskMode};
use shared_types::msg::{CycleMode, SolverOutcome, TaskKind};
use shared_types::NQ;
use tita_model::home_configuration;
use tita_model::kinematics::coord;
use tita_model::BUILTIN_URDF;

/// KKT tolerance (relative to the size of each condition's terms, see [`kkt_error`]).
const KKT_TOL: f64 = 1e-9;
/// Clarabel's gap and feasibility tolerances for the reference solves.
const REF_TOL: f64 = 1e-12;
/// x of a dumped record against a re-solve, relative to 1 + ‖x‖∞ (see [`agreement_bound`]).
const AGREE_TOL: f64 = 1e-5;

/// How far Clarabel's point may lie from the optimum x*: f is strongly convex with modulus
/// λ_min(P), so a point whose objective exceeds f* by δ lies within √(2δ/λ_min) of x*; Clarabel
/// stops at a relative gap of [`REF_TOL`], δ ≈ REF_TOL (1 + |f*|). A factor 10 covers the
/// stopping point's own small infeasibility.
fn agreement_bound(qp: &DenseQp, f_opt: f64) -> f64 {
    let lambda_min = qp.p.clone().symmetric_eigenvalues().min();
    10.0 * (2.0 * REF_TOL * (1.0 + f_opt.abs()) / lambda_min).sqrt()
}

/// One QP the planner solved, with where it came from.
struct Instance {
    scenario: &'static str,
    kind: QpKind,
    qp: DenseQp,
    /// Infeasible by construction.
    constructed_infeasible: bool,
}

/// The scenarios: (name, task kind, target, mode, seconds).
fn scenarios(
    cfg: &Config,
    planner: &Planner,
) -> Vec<(&'static str, TaskKind, [f64; 3], EeTaskMode, f64)> {
    let start: [f64; 3] = planner
        .kinematics()
        .ee_position(&home_configuration(&cfg.robot))
        .into();
    vec![
        (
            "reach",
            TaskKind::Reach,
            paper_reach_target(start),
            EeTaskMode::Auto,
            5.0,
        ),
        (
            "side",
            TaskKind::Reach,
            [1.0, 1.0, 0.6],
            EeTaskMode::Auto,
            5.0,
        ),
        (
            "side-soft",
            TaskKind::Reach,
            [1.0, 1.0, 0.6],
            EeTaskMode::Soft,
            1.0,
        ),
        (
            "unreachable",
            TaskKind::Reach,
            [1.0, start[1], 2.0],
            EeTaskMode::Auto,
            3.0,
        ),
        (
            "unreachable-hard",
            TaskKind::Reach,
            [1.0, start[1], 2.0],
            EeTaskMode::Hard,
            1.0,
        ),
        ("stand", TaskKind::Stand, start, EeTaskMode::Auto, 1.0),
    ]
}

/// Every QP the planner (default configuration: active-set backend) solves along the scenarios.
fn collect() -> Vec<Instance> {
    let cfg = Config::default();
    let probe = Planner::new(&cfg, BUILTIN_URDF).expect("planner");
    let mut out = Vec::new();
    for (name, kind, target, mode, seconds) in scenarios(&cfg, &probe) {
        let mut planner = Planner::new(&cfg, BUILTIN_URDF).expect("planner");
        let mut plant = KinematicPlant::at_rest(home_configuration(&cfg.robot), cfg.timing.dt_s);
        planner
            .set_task(TaskRequest {
                id: 1,
                kind,
                target_m: target,
                duration_s: 0.0,
                mode: Some(mode),
                sent_s: None,
                orientation: None,
            })
            .expect("task");
        for _ in 0..(seconds / cfg.timing.dt_s).round() as usize {
            let o = planner.step(&plant.input()).expect("cycle");
            let [(hard, _, _), (soft, _, _)] = planner.last_problems();
            // Which problems this cycle solved follows from the mode's definition.
            let solved_hard = matches!(mode, EeTaskMode::Auto | EeTaskMode::Hard);
            let solved_soft = mode == EeTaskMode::Soft || o.mode == CycleMode::Relaxed;
            if solved_hard {
                out.push(Instance {
                    scenario: name,
                    kind: QpKind::Hard,
                    qp: hard.clone(),
                    constructed_infeasible: false,
                });
            }
            if solved_soft {
                out.push(Instance {
                    scenario: name,
                    kind: QpKind::Soft,
                    qp: soft.clone(),
                    constructed_infeasible: false,
                });
            }
            plant.apply(&o);
        }
    }
    out
}

/// Hard instances made infeasible by construction: every bounded direction pinned to an
/// interval of width 2h around the point x⁰ + e_J2 (x⁰: the unconstrained-by-bounds start,
/// here simply zero), which with the rolling row fixes all 7 accelerations to within a box; the
/// EE rows J x = r then cannot hold when the EE residual at the box centre exceeds what the box
/// can absorb, ‖J‖ h √7. That margin is checked (it is the infeasibility proof) before an
/// instance is used.
fn constructed_infeasible(natural: &[Instance], every: usize) -> Vec<Instance> {
    let half_width = 1e-6;
    let mut out = Vec::new();
    for inst in natural
        .iter()
        .filter(|i| i.kind == QpKind::Hard)
        .step_by(every)
    {
        let mut qp = inst.qp.clone();
        // Centre: the accelerations that the direction rows see as (0, 0, 0, 0, 0, 1, 0) in
        // (forward, height, yaw, J1, J2, J3), lateral fixed by the rolling row.
        let centre_dir: [f64; N_DIR] = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        for (d, centre) in centre_dir.iter().enumerate() {
            let up = HARD_FIRST_BOUND + 2 * d;
            qp.b[up] = centre + half_width;
            qp.b[up + 1] = -(centre - half_width);
        }
        // The box's centre point: forward f and lateral l from the forward and rolling rows.
        let fwd = [
            qp.a[(HARD_FIRST_BOUND, coord::X)],
            qp.a[(HARD_FIRST_BOUND, coord::Y)],
        ];
        let roll = [qp.a[(3, coord::X)], qp.a[(3, coord::Y)]];
        let det = fwd[0] * roll[1] - fwd[1] * roll[0];
        let (f, l) = (centre_dir[0], qp.b[3]);
        let mut centre = DVector::zeros(7);
        centre[coord::X] = (f * roll[1] - fwd[1] * l) / det;
        centre[coord::Y] = (fwd[0] * l - roll[0] * f) / det;
        centre[coord::J2] = 1.0;
        let j = qp.a.rows(0, 3).clone_owned();
        let residual = (&j * &centre - qp.b.rows(0, 3)).norm();
        // Within the box every coordinate moves by at most h (x, y by h/|det| each).
        let slack = j.norm() * half_width * 7f64.sqrt() * (1.0 + 2.0 / det.abs());
        if residual > 10.0 * slack {
            out.push(Instance {
                scenario: inst.scenario,
                kind: QpKind::Hard,
                qp,
                constructed_infeasible: true,
            });
        }
    }
    out
}

/// The largest violation of each KKT condition, each relative to the size of its terms:
/// stationarity ‖Px + c + Aᵀz‖∞ / (1 + ‖Px‖∞ + ‖c‖∞ + ‖Aᵀz‖∞), primal feasibility per row
/// / (1 + |b_i|), multiplier sign −z_i / (1 + ‖z‖∞), complementarity |z_i s_i| / ((1 + |b_i|)
/// (1 + ‖z‖∞)).
#[derive(Debug, Clone, Copy, Default)]
struct KktError {
    stationarity: f64,
    primal: f64,
    sign: f64,
    complementarity: f64,
}

impl KktError {
    fn worst(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.sign)
            .max(self.complementarity)
    }

    fn max(self, o: Self) -> Self {
        Self {
            stationarity: self.stationarity.max(o.stationarity),
            primal: self.primal.max(o.primal),
            sign: self.sign.max(o.sign),
            complementarity: self.complementarity.max(o.complementarity),
        }
    }
}

fn kkt_error(qp: &DenseQp, x: &[f64], z: &[f64]) -> KktError {
    let x = DVector::from_column_slice(x);
    let z = DVector::from_column_slice(z);
    let px = &qp.p * &x;
    let atz = qp.a.transpose() * &z;
    let stat = &px + &qp.c + &atz;
    let ax = &qp.a * &x;
    let z_scale = 1.0 + z.amax();
    let mut e = KktError {
        stationarity: stat.amax() / (1.0 + px.amax() + qp.c.amax() + atz.amax()),
        ..KktError::default()
    };
    for i in 0..qp.m() {
        let slack = qp.b[i] - ax[i];
        let scale = 1.0 + qp.b[i].abs();
        if i < qp.n_eq {
            e.primal = e.primal.max(slack.abs() / scale);
        } else {
            e.primal = e.primal.max(-slack / scale);
            e.sign = e.sign.max(-z[i] / z_scale);
            e.complementarity = e
                .complementarity
                .max((z[i] * slack).abs() / (scale * z_scale));
        }
    }
    e
}

fn objective(qp: &DenseQp, x: &[f64]) -> f64 {
    let x = DVector::from_column_slice(x);
    0.5 * x.dot(&(&qp.p * &x)) + qp.c.dot(&x)
}

/// Clarabel at tight tolerances, for problems shaped like the planner's hard and soft ones.
fn reference_solvers() -> (ClarabelSolver, ClarabelSolver) {
    let settings = || {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(200)
            .tol_gap_abs(REF_TOL)
            .tol_gap_rel(REF_TOL)
            .tol_feas(REF_TOL)
            .tol_ktratio(1e-8)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_threads(1)
            .build()
            .expect("settings")
    };
    let build = |(qp, p, a): (DenseQp, Pattern, Pattern)| {
        ClarabelSolver::with_settings(&qp, p, a, settings()).expect("reference solver")
    };
    (build(hard_structure()), build(soft_structure()))
}

#[derive(Default)]
struct SolverStats {
    instances: BTreeMap<(&'static str, &'static str), usize>,
    solved: usize,
    infeasible_both: usize,
    constructed: usize,
    kkt_worst: KktError,
    /// Worst ‖Δx‖₂ over its bound.
    x_disagreement_worst: f64,
    x_disagreement_abs_worst: f64,
    objective_disagreement_worst: f64,
    /// (kind, number of active bounds) → instances.
    active_histogram: BTreeMap<(&'static str, u32), usize>,
    iterations_max: u32,
    clarabel_not_solved: usize,
}

fn kind_name(k: QpKind) -> &'static str {
    match k {
        QpKind::Hard => "hard",
        QpKind::Soft => "soft",
    }
}

#[test]
fn active_set_agrees_with_kkt_and_clarabel_on_planner_instances() {
    let cfg = Config::default();
    let natural = collect();
    let constructed = constructed_infeasible(&natural, 10);
    let (mut ref_hard, mut ref_soft) = reference_solvers();
    let mut as_hard =
        ActiveSetSolver::<NQ>::new(&hard_structure().0, &cfg.planner.solver).expect("as");
    let mut as_soft =
        ActiveSetSolver::<NQ>::new(&soft_structure().0, &cfg.planner.solver).expect("as");
    let mut st = SolverStats::default();
    let mut failures = Vec::new();
    let total = natural.len() + constructed.len();
    for inst in natural.iter().chain(&constructed) {
        let key = if inst.constructed_infeasible {
            "constructed-infeasible"
        } else {
            inst.scenario
        };
        *st.instances.entry((key, kind_name(inst.kind))).or_default() += 1;
        let (active_set, reference) = match inst.kind {
            QpKind::Hard => (&mut as_hard, &mut ref_hard),
            QpKind::Soft => (&mut as_soft, &mut ref_soft),
        };
        let rep = active_set.solve(&inst.qp).expect("active-set solve");
        let cl = reference.solve(&inst.qp).expect("clarabel solve");
        st.iterations_max = st.iterations_max.max(rep.iterations);
        let mut fail = |what: String| {
            if failures.len() < 20 {
                failures.push(format!("{key} {:?}: {what}", inst.kind));
            }
        };
        match active_set.outcome() {
            ActiveSetOutcome::Solved => {
                st.solved += 1;
                let e = kkt_error(&inst.qp, active_set.x(), active_set.z());
                st.kkt_worst = st.kkt_worst.max(e);
                if e.worst() > KKT_TOL {
                    fail(format!("KKT {e:?}"));
                }
                let active = (0..inst.qp.m())
                    .filter(|&r| active_set.row_active(r))
                    .count() as u32;
                *st.active_histogram
                    .entry((kind_name(inst.kind), active))
                    .or_default() += 1;
                if inst.constructed_infeasible {
                    fail("solved an instance infeasible by construction".into());
                }
                if cl.outcome == SolverOutcome::Solved {
                    let (xa, xc) = (active_set.x(), reference.x());
                    let dx = xa
                        .iter()
                        .zip(xc)
                        .map(|(a, c)| (a - c).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    let (fa, fc) = (objective(&inst.qp, xa), objective(&inst.qp, xc));
                    let df = (fa - fc).abs() / (1.0 + fa.abs());
                    let bound = agreement_bound(&inst.qp, fa);
                    st.x_disagreement_worst = st.x_disagreement_worst.max(dx / bound);
                    st.x_disagreement_abs_worst = st.x_disagreement_abs_worst.max(dx);
                    st.objective_disagreement_worst = st.objective_disagreement_worst.max(df);
                    if dx > bound {
                        fail(format!("x differs from Clarabel's by {dx:e} > {bound:e}"));
                    }
                    // The gap Clarabel stops at is measured on its scaled problem and relative to
                    // max(1, |f|) of its primal and dual objectives: allow 100x.
                    if df > 100.0 * REF_TOL {
                        fail(format!("objective differs from Clarabel's by {df:e}"));
                    }
                } else {
                    st.clarabel_not_solved += 1;
                    if cl.outcome == SolverOutcome::PrimalInfeasible {
                        fail("Clarabel says infeasible, active set solved (KKT holds)".into());
                    }
                }
            }
            ActiveSetOutcome::Infeasible { rows } => {
                if cl.outcome != SolverOutcome::PrimalInfeasible {
                    fail(format!(
                        "active set infeasible (rows {rows:b}), Clarabel {:?}",
                        cl.outcome
                    ));
                } else {
                    st.infeasible_both += 1;
                }
                if rows == 0 {
                    fail("infeasibility without rows".into());
                }
                if inst.constructed_infeasible {
                    st.constructed += 1;
                }
            }
            other => fail(format!("active set {other:?}")),
        }
    }
    println!("QP instances: {total}");
    for ((scenario, kind), n) in &st.instances {
        println!("  {scenario:>22} {kind}: {n}");
    }
    println!(
        "solved {}, infeasible (both solvers) {} of which constructed {}, Clarabel not \
         (fully) solved on a solved instance {}",
        st.solved, st.infeasible_both, st.constructed, st.clarabel_not_solved
    );
    println!("worst KKT (relative): {:?}", st.kkt_worst);
    println!(
        "worst disagreement with Clarabel (tolerances {REF_TOL:e}, status Solved): |dx| {:.2e} \
         ({:.3} of its bound), objective {:.2e} (relative to 1 + |f|)",
        st.x_disagreement_abs_worst, st.x_disagreement_worst, st.objective_disagreement_worst
    );
    println!("most active-set steps in one solve: {}", st.iterations_max);
    println!("active bounds at the optimum (kind, count: instances):");
    for ((kind, count), n) in &st.active_histogram {
        println!("  {kind} {count}: {n}");
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(total >= 10_000, "{total} instances");
    // Guaranteed by construction: every constructed instance is infeasible for both.
    assert_eq!(st.constructed, constructed.len());
}

/// A dumped record, read back and re-solved by a fresh Clarabel, gives the planner's x.
#[test]
fn dumped_record_resolves_to_the_same_x() {
    let cfg = Config::default();
    let mut planner = Planner::new(&cfg, BUILTIN_URDF).expect("planner");
    let q0 = home_configuration(&cfg.robot);
    let start: [f64; 3] = planner.kinematics().ee_position(&q0).into();
    let mut plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: paper_reach_target(start),
            duration_s: 0.0,
            mode: None,
            sent_s: None,
            orientation: None,
        })
        .expect("task");
    let mut lines = Vec::new();
    for cycle in 0..2000u64 {
        let o = planner.step(&plant.input()).expect("cycle");
        if cycle % 250 == 0 {
            for r in planner.last_qp_records(cycle) {
                lines.push(r.to_json_line().expect("json"));
            }
        }
        plant.apply(&o);
    }
    assert_eq!(lines.len(), 8, "one hard problem every 250th cycle");
    let (mut ref_hard, mut ref_soft) = reference_solvers();
    for line in &lines {
        let rec = QpRecord::from_json_line(line).expect("parse");
        assert_eq!(rec.status, "solved");
        let qp = rec.to_dense();
        let solver = match rec.kind {
            QpKind::Hard => &mut ref_hard,
            QpKind::Soft => &mut ref_soft,
        };
        let rep = solver.solve(&qp).expect("solve");
        assert!(
            rep.outcome.is_success(),
            "cycle {}: {:?}",
            rec.cycle,
            rep.outcome
        );
        let scale = 1.0 + rec.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in rec.x.iter().zip(solver.x()) {
            assert!(
                (a - b).abs() <= AGREE_TOL * scale,
                "cycle {}: {:?} vs {:?}",
                rec.cycle,
                rec.x,
                solver.x()
            );
        }
    }
    // The record's keys, as documented.
    let v: serde_json::Value = serde_json::from_str(&lines[0]).expect("json");
    for key in [
        "cycle", "kind", "P", "q", "A_eq", "b_eq", "C", "l", "u", "solver", "status", "x",
    ] {
        assert!(v.get(key).is_some(), "key {key} missing in {}", lines[0]);
    }
    assert_eq!(v["solver"], "active-set");
    assert_eq!(v["kind"], "hard");
}

/// Clarabel's settings compared on the same instances: time per solve, iterations, outcome and
/// distance to the active-set optimum (KKT-checked above). A measurement, not a check: run it in
/// release, `cargo test --release -p planner-svc --test qp_instances -- --ignored --nocapture`.
#[test]
#[ignore = "measurement: prints timings; run in release"]
fn clarabel_settings_survey() {
    use std::time::Instant;
    let cfg = Config::default();
    let natural = collect();
    let exact: Vec<Option<Vec<f64>>> = {
        let mut h =
            ActiveSetSolver::<NQ>::new(&hard_structure().0, &cfg.planner.solver).expect("as");
        let mut s =
            ActiveSetSolver::<NQ>::new(&soft_structure().0, &cfg.planner.solver).expect("as");
        natural
            .iter()
            .map(|i| {
                let solver = match i.kind {
                    QpKind::Hard => &mut h,
                    QpKind::Soft => &mut s,
                };
                solver.solve(&i.qp).expect("solve");
                (solver.outcome() == ActiveSetOutcome::Solved).then(|| solver.x().to_vec())
            })
            .collect()
    };
    // The robot at rest at home: the stand scenario's first problems (what the planner builds
    // its solvers from).
    let first = |kind: QpKind| {
        natural
            .iter()
            .find(|i| i.scenario == "stand" && i.kind == kind)
            .or_else(|| natural.iter().find(|i| i.kind == kind))
            .map(|i| i.qp.clone())
            .expect("an instance of each kind")
    };
    let representative = [first(QpKind::Hard), first(QpKind::Soft)];
    struct Variant {
        name: &'static str,
        from_zero: bool,
        equilibrate: bool,
        refine: bool,
        tol: f64,
    }
    let v = |name, from_zero, equilibrate, refine, tol| Variant {
        name,
        from_zero,
        equilibrate,
        refine,
        tol,
    };
    let variants = [
        v(
            "built from zeros, equilibrate on (before)",
            true,
            true,
            true,
            1e-8,
        ),
        v("equilibrate off", false, false, true, 1e-8),
        v("equilibrate from representative", false, true, true, 1e-8),
        v(
            "representative, no iterative refinement",
            false,
            true,
            false,
            1e-8,
        ),
        v("off, no iterative refinement", false, false, false, 1e-8),
        v("representative, tolerances 1e-6", false, true, true, 1e-6),
        v("representative, tolerances 1e-10", false, true, true, 1e-10),
    ];
    println!(
        "{} instances; times per solve, release build",
        natural.len()
    );
    for var in &variants {
        let settings = || {
            DefaultSettingsBuilder::default()
                .verbose(false)
                .max_iter(cfg.planner.solver.max_iter)
                .tol_gap_abs(var.tol)
                .tol_gap_rel(var.tol)
                .tol_feas(var.tol)
                .equilibrate_enable(var.equilibrate)
                .iterative_refinement_enable(var.refine)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .max_threads(1)
                .build()
                .expect("settings")
        };
        let build = |(zero, p, a): (DenseQp, Pattern, Pattern), rep: &DenseQp| {
            let from = if var.from_zero { &zero } else { rep };
            ClarabelSolver::with_settings(from, p, a, settings()).expect("solver")
        };
        let mut hard = build(hard_structure(), &representative[0]);
        let mut soft = build(soft_structure(), &representative[1]);
        let mut times = Vec::with_capacity(natural.len());
        let (mut iters, mut not_solved, mut worst_dx, mut dxs) = (0u64, 0, 0.0f64, Vec::new());
        for (inst, exact) in natural.iter().zip(&exact) {
            let solver = match inst.kind {
                QpKind::Hard => &mut hard,
                QpKind::Soft => &mut soft,
            };
            let t0 = Instant::now();
            let rep = solver.solve(&inst.qp).expect("solve");
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            iters += u64::from(rep.iterations);
            match (exact, rep.outcome.is_success()) {
                (Some(x), true) => {
                    let scale = 1.0 + x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let dx = x
                        .iter()
                        .zip(solver.x())
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                        / scale;
                    worst_dx = worst_dx.max(dx);
                    dxs.push(dx);
                }
                (Some(_), false) => not_solved += 1,
                _ => {}
            }
        }
        times.sort_by(f64::total_cmp);
        dxs.sort_by(f64::total_cmp);
        let pct = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "{:<44} solve p50 {:6.2} µs p99 {:6.2} µs max {:7.2} µs; iterations {:.2}; \
             not solved {not_solved}; |dx| p50 {:.1e} p99 {:.1e} max {:.1e}",
            var.name,
            pct(&times, 0.5),
            pct(&times, 0.99),
            pct(&times, 1.0),
            iters as f64 / natural.len() as f64,
            pct(&dxs, 0.5),
            pct(&dxs, 0.99),
            worst_dx,
        );
    }
}
