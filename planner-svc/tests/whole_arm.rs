//! The whole arm's planner (`Planner::whole_arm`: 10 coordinates, torso x, y, z, yaw and
//! J1..J6) in closed loop with a kinematic plant: 6-D reach targets over the workspace, tool
//! down (roll free) and tool level (whole orientation).
//!
//! Measured on each: the tool's position and orientation error along the way (against the
//! reference) and after it settles (against the target), the joints against their limits, the
//! cycles whose hard problem was relaxed or failed, and the active-set solution against KKT and
//! against Clarabel on problems of the run.

use clarabel::solver::DefaultSettingsBuilder;
use nalgebra::{Rotation3, Vector3};
use planner_svc::orientation::{orientation_error, OrientationMask};
use planner_svc::planner::ToolOrientation;
use planner_svc::plant::KinematicPlant;
use planner_svc::qp::interior_point::ClarabelSolver;
use planner_svc::qp::kkt::KktResiduals;
use planner_svc::qp::problem::DenseQp;
use planner_svc::qp::solver::QpSolver;
use planner_svc::qp::{Formulation, NQ_ARM, N_DIR_ARM};
use planner_svc::{Planner, PlannerError, TaskRequest};
use shared_types::config::{Config, OrientationMode};
use shared_types::msg::{CycleMode, TaskKind};
use shared_types::NQ;
use tita_model::pose::{coord, PoseKinematics, Tilt};
use tita_model::{home_configuration, RobotModel, BUILTIN_URDF};

/// One 6-D reach: target offset from the start, orientation, mask.
struct Target {
    name: &'static str,
    offset_m: Vector3<f64>,
    rotation: Rotation3<f64>,
    mask: OrientationMask,
}

/// What one run measured.
#[derive(Debug, Default)]
struct Measured {
    tracking_max_m: f64,
    tracking_max_rad: f64,
    steady_max_m: f64,
    steady_max_rad: f64,
    relaxed: u32,
    failed: u32,
    fallbacks: u64,
    /// Largest excursion of a joint beyond its URDF range, rad.
    limit_excess_rad: f64,
    kkt_checked: u32,
    /// Largest distance between the active-set and Clarabel points, relative to 1 + |x|∞.
    clarabel_gap: f64,
}

fn home() -> [f64; NQ_ARM] {
    let cfg = Config::default();
    let mut q = [0.0; NQ_ARM];
    q[..NQ].copy_from_slice(&home_configuration(&cfg.robot));
    q[coord::J1 + 3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
    q
}

/// The whole arm's planner and a kinematic plant at rest at home; the tool point there.
fn at_home(
    cfg: &Config,
) -> (
    PoseKinematics,
    Planner<NQ_ARM, N_DIR_ARM>,
    KinematicPlant<NQ_ARM>,
    Vector3<f64>,
) {
    let model = RobotModel::from_urdf_str(BUILTIN_URDF).expect("urdf");
    let kin = PoseKinematics::new(model);
    let planner = Planner::whole_arm(cfg, BUILTIN_URDF).expect("planner");
    let plant = KinematicPlant::at_rest(home(), cfg.timing.dt_s);
    let start_m = kin
        .evaluate(&plant.q, &plant.qd, Tilt::default())
        .position_m;
    (kin, planner, plant, start_m)
}

/// Drives the robot from home to `target` in `duration_s`, then holds for 2 s.
fn run(cfg: &Config, target: &Target, duration_s: f64) -> Measured {
    let model = RobotModel::from_urdf_str(BUILTIN_URDF).expect("urdf");
    let ranges = model.arm_ranges;
    let kin = PoseKinematics::new(model);
    let mut planner = Planner::whole_arm(cfg, BUILTIN_URDF).expect("planner");
    let dt = cfg.timing.dt_s;
    let mut plant = KinematicPlant::at_rest(home(), dt);
    let start = kin.evaluate(&plant.q, &plant.qd, Tilt::default());
    let goal_m = start.position_m + target.offset_m;
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: goal_m.into(),
            duration_s,
            mode: None,
            sent_s: None,
            orientation: Some(ToolOrientation {
                rotation: target.rotation,
                mask: target.mask,
            }),
        })
        .expect("task");
    let mut m = Measured::default();
    let cycles = ((duration_s + 2.0) / dt).round() as usize;
    for i in 0..cycles {
        let out = planner.step(&plant.input()).expect("cycle");
        let pose = kin.evaluate(&plant.q, &plant.qd, Tilt::default());
        let e_m = (Vector3::from(out.ee_desired_m) - pose.position_m).norm();
        m.tracking_max_m = m.tracking_max_m.max(e_m);
        m.tracking_max_rad = m.tracking_max_rad.max(out.orientation_error_rad);
        if plant.time_s > duration_s + 1.0 {
            let e_goal_rad =
                orientation_error(&pose.rotation, &target.rotation, target.mask).norm();
            m.steady_max_m = m.steady_max_m.max((goal_m - pose.position_m).norm());
            m.steady_max_rad = m.steady_max_rad.max(e_goal_rad);
        }
        match out.mode {
            CycleMode::Relaxed => m.relaxed += 1,
            CycleMode::Fallback => m.failed += 1,
            _ => {}
        }
        if out.mode == CycleMode::Hard && i % 97 == 0 {
            let (qp, x, z) = planner.last_problems()[0];
            check_against_clarabel(qp, x, z, &mut m);
        }
        plant.apply(&out);
        for (k, r) in ranges.iter().enumerate() {
            let v = plant.q[coord::J1 + k];
            let excess = (r.lower_rad - v).max(v - r.upper_rad).max(0.0);
            m.limit_excess_rad = m.limit_excess_rad.max(excess);
        }
    }
    m.fallbacks = planner.counters().solver_fallbacks;
    m
}

/// The active-set point against KKT and against Clarabel at tight tolerances.
fn check_against_clarabel(qp: &DenseQp, x: &[f64], z: &[f64], m: &mut Measured) {
    let res = KktResiduals::evaluate(qp, x, z);
    assert!(res.holds(qp, x, 1e-9), "KKT: {res:?}");
    let (_, p, a) = Formulation::<NQ_ARM, N_DIR_ARM>::hard_structure();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-8)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_threads(1)
        .build()
        .expect("settings");
    let mut clarabel = ClarabelSolver::with_settings(qp, p, a, settings).expect("clarabel");
    let r = clarabel.solve(qp).expect("solve");
    assert!(r.outcome.is_success(), "{:?}", r.outcome);
    let scale = 1.0 + x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let gap = x
        .iter()
        .zip(clarabel.x())
        .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()))
        / scale;
    m.clarabel_gap = m.clarabel_gap.max(gap);
    m.kkt_checked += 1;
}

fn targets() -> Vec<Target> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let down = Rotation3::from_euler_angles(PI, 0.0, 0.0);
    // Tool axis (z) along world x, and along world y; the tool's x axis up in both.
    let level_ahead = Rotation3::from_euler_angles(0.0, FRAC_PI_2, 0.0);
    let level_left = Rotation3::from_euler_angles(-FRAC_PI_2, 0.0, 0.0);
    // Tool down is within reach only with the tool point below about 0.59 m (J5's range).
    vec![
        Target {
            name: "ahead, tool down",
            offset_m: Vector3::new(0.3, 0.0, -0.45),
            rotation: down,
            mask: OrientationMask::POINT,
        },
        Target {
            name: "ahead, tool level",
            offset_m: Vector3::new(0.3, 0.0, -0.3),
            rotation: level_ahead,
            mask: OrientationMask::ALL,
        },
        Target {
            name: "beside, tool level",
            offset_m: Vector3::new(0.0, 0.4, 0.0),
            rotation: level_left,
            mask: OrientationMask::ALL,
        },
        Target {
            name: "low, tool down",
            offset_m: Vector3::new(0.2, -0.2, -0.55),
            rotation: down,
            mask: OrientationMask::POINT,
        },
        Target {
            name: "high, tool level",
            offset_m: Vector3::new(0.2, 0.0, 0.15),
            rotation: level_ahead,
            mask: OrientationMask::ALL,
        },
    ]
}

fn print_header() {
    println!(
        "{:<22} {:>9} {:>10} {:>10} {:>11} {:>7} {:>6} {:>9}",
        "target",
        "track mm",
        "track mrad",
        "steady mm",
        "steady mrad",
        "relaxed",
        "failed",
        "clarabel"
    );
}

fn print_row(name: &str, m: &Measured) {
    println!(
        "{:<22} {:>9.4} {:>10.4} {:>10.6} {:>11.6} {:>7} {:>6} {:>9.1e} ({} checked)",
        name,
        m.tracking_max_m * 1e3,
        m.tracking_max_rad * 1e3,
        m.steady_max_m * 1e3,
        m.steady_max_rad * 1e3,
        m.relaxed,
        m.failed,
        m.clarabel_gap,
        m.kkt_checked
    );
}

/// The whole arm's targets for every 6-D reach, and the hard problem's solutions against KKT and
/// Clarabel.
fn assert_converged(name: &str, m: &Measured) {
    assert_eq!(m.failed, 0, "{name}");
    assert_eq!(m.fallbacks, 0, "{name}");
    assert!(m.limit_excess_rad < 1e-9, "{name}");
    assert!(m.kkt_checked > 0 && m.clarabel_gap < 1e-5, "{name}: {m:?}");
    // Steady 0.1 mm and 1 mrad, tracking 5 mm and 10 mrad.
    assert!(
        m.steady_max_m < 1e-4 && m.steady_max_rad < 1e-3,
        "{name}: {m:?}"
    );
    assert!(
        m.tracking_max_m < 5e-3 && m.tracking_max_rad < 10e-3,
        "{name}: {m:?}"
    );
}

#[test]
fn six_d_reaches_over_the_workspace_converge() {
    let cfg = Config::default();
    print_header();
    for target in targets() {
        let m = run(&cfg, &target, 3.0);
        print_row(target.name, &m);
        let name = target.name;
        assert_converged(name, &m);
        // Regression bounds, about 3x the largest figure measured over these targets
        // (tracking 0.026 mm and 0.31 mrad, steady 0.17 um and 0.37 urad, 37 relaxed cycles
        // while the base turns for the target beside).
        assert!(
            m.tracking_max_m < 0.08e-3 && m.tracking_max_rad < 1e-3,
            "{name}: {m:?}"
        );
        assert!(
            m.steady_max_m < 0.5e-6 && m.steady_max_rad < 1.2e-6,
            "{name}: {m:?}"
        );
        assert!(m.relaxed <= 100, "{name}: {m:?}");
    }
}

/// With the orientation weighted instead of hard, the same reaches still converge.
#[test]
fn weighted_orientation_reaches_converge() {
    let mut cfg = Config::default();
    cfg.planner.orientation.mode = OrientationMode::Weighted;
    print_header();
    for target in targets() {
        let m = run(&cfg, &target, 3.0);
        print_row(target.name, &m);
        assert_converged(target.name, &m);
    }
}

/// The paper's planner refuses an orientation by name; the whole arm's refuses a non-finite
/// one; neither loses its running task.
#[test]
fn orientation_tasks_are_checked() {
    let cfg = Config::default();
    let task = |rotation: Rotation3<f64>| TaskRequest {
        id: 2,
        kind: TaskKind::Reach,
        target_m: [0.8, 0.0, 0.8],
        duration_s: 0.0,
        mode: None,
        sent_s: None,
        orientation: Some(ToolOrientation {
            rotation,
            mask: OrientationMask::ALL,
        }),
    };
    let paper = Planner::new(&cfg, BUILTIN_URDF).expect("planner");
    let err = paper
        .check_task(&task(Rotation3::identity()))
        .expect_err("refused");
    assert!(
        matches!(err, PlannerError::OrientationNeedsWholeArm),
        "{err}"
    );
    assert!(err.to_string().contains("whole arm"), "{err}");
    let arm = Planner::whole_arm(&cfg, BUILTIN_URDF).expect("planner");
    let nan = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(f64::NAN));
    assert!(matches!(
        arm.check_task(&task(nan)),
        Err(PlannerError::NonFiniteOrientation)
    ));
    assert!(arm.check_task(&task(Rotation3::identity())).is_ok());
}

/// Tool down 0.73 m up lies beyond the wrist's range (tool down needs the tool point below
/// about 0.59 m): the orientation gives way, the position does not. The cycles count as
/// relaxed and none fails. (The orientation's best effort is local: measured, the tool ended
/// 1.38 rad from pointing down, the arm folded, J3 near its limit.)
#[test]
fn an_orientation_out_of_reach_gives_way_to_the_position() {
    let cfg = Config::default();
    let target = Target {
        name: "ahead, tool down, too high",
        offset_m: Vector3::new(0.3, 0.0, -0.2),
        rotation: Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        mask: OrientationMask::POINT,
    };
    print_header();
    let m = run(&cfg, &target, 3.0);
    print_row(target.name, &m);
    assert_eq!(m.failed, 0);
    assert!(m.relaxed > 1000, "{m:?}");
    assert!(m.limit_excess_rad < 1e-9);
    // Measured 0.081 mm.
    assert!(m.steady_max_m < 0.25e-3, "{m:?}");
    assert!(m.steady_max_rad > 0.05, "{m:?}");
}

/// An orientation offset turns the reference: the tool settles on the turned target exactly,
/// while the reported error stays against the unturned reference.
#[test]
fn an_orientation_offset_turns_the_reference() {
    let cfg = Config::default();
    let (kin, mut planner, mut plant, start) = at_home(&cfg);
    let target = Rotation3::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0);
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: (start + Vector3::new(0.1, 0.0, -0.1)).into(),
            duration_s: 1.0,
            mode: None,
            sent_s: None,
            orientation: Some(ToolOrientation {
                rotation: target,
                mask: OrientationMask::ALL,
            }),
        })
        .expect("task");
    let offset = Vector3::new(0.0, 0.01, -0.005);
    planner.set_orientation_offset(offset);
    let mut reported = 0.0;
    for _ in 0..3000 {
        let out = planner.step(&plant.input()).expect("cycle");
        reported = out.orientation_error_rad;
        plant.apply(&out);
    }
    let rotation = kin.evaluate(&plant.q, &plant.qd, Tilt::default()).rotation;
    let turned = Rotation3::new(offset) * target;
    assert!(orientation_error(&rotation, &turned, OrientationMask::ALL).norm() < 1e-6);
    assert!((reported - offset.norm()).abs() < 1e-6, "{reported}");
}

/// A grip and a stand after a 6-D reach hold the tool as the reach left it: they keep its
/// orientation task (the posture task would otherwise turn the wrist home, and a grasped object
/// with it), the status names the orientation held, and they do not wait for the reach's turn,
/// which has ended.
#[test]
fn a_grip_and_a_stand_keep_the_reachs_orientation() {
    let cfg = Config::default();
    let (kin, mut planner, mut plant, start) = at_home(&cfg);
    let down = Rotation3::from_euler_angles(0.0, std::f64::consts::PI, 0.0);
    let goal_m = start + Vector3::new(0.3, 0.0, -0.4);
    // The reach lasts 2 s; a grip and a stand give no duration.
    let request = |id: u64, kind: TaskKind, orientation: Option<ToolOrientation>| TaskRequest {
        id,
        kind,
        target_m: goal_m.into(),
        duration_s: if kind == TaskKind::Reach { 2.0 } else { 0.0 },
        mode: None,
        sent_s: None,
        orientation,
    };
    let reach = ToolOrientation {
        rotation: down,
        mask: OrientationMask::ALL,
    };
    planner
        .set_task(request(1, TaskKind::Reach, Some(reach)))
        .expect("reach");
    let mut steps = |planner: &mut Planner<NQ_ARM, N_DIR_ARM>, s: f64| {
        let mut worst = (0.0_f64, 0.0_f64);
        for _ in 0..(s / cfg.timing.dt_s).round() as usize {
            let out = planner.step(&plant.input()).expect("cycle");
            plant.apply(&out);
            let pose = kin.evaluate(&plant.q, &plant.qd, Tilt::default());
            let e = orientation_error(&pose.rotation, &down, OrientationMask::ALL).norm();
            worst = (
                worst.0.max((goal_m - pose.position_m).norm()),
                worst.1.max(e),
            );
        }
        worst
    };
    steps(&mut planner, 3.0);
    for (id, kind) in [(2, TaskKind::Grip), (3, TaskKind::Stand)] {
        planner.set_task(request(id, kind, None)).expect("task");
        // The reach's turn ended long ago: nothing left to wait for (it lengthened the stand to
        // the reach's whole turn).
        steps(&mut planner, 0.001);
        assert_eq!(planner.task_duration_s(), 0.0, "{kind:?}");
        let (off_m, off_rad) = steps(&mut planner, 3.0);
        println!(
            "{kind:?} after the reach: {:.2e} m, {:.2e} rad",
            off_m, off_rad
        );
        // Measured: 2.5e-8 m and 2.9e-12 rad through the grip, less through the stand (before
        // the grip kept the orientation, the wrist turned 0.89 rad).
        assert!(
            off_m < 1e-7 && off_rad < 1e-9,
            "{kind:?}: {off_m} m, {off_rad} rad"
        );
        let (held, mask) = planner.task_orientation().expect("the orientation held");
        assert_eq!(mask, OrientationMask::ALL);
        assert!(orientation_error(&held, &down, mask).norm() < 1e-12);
    }
}
