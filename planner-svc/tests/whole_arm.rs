//! The whole arm's QP (10 variables: torso x, y, z, yaw and J1..J6) in closed loop with a
//! kinematic plant: 6-D reach targets over the workspace, tool down (roll free) and tool level
//! (whole orientation), driven by the position and orientation tasks of `qp::ToolTask`.
//!
//! Measured on each: the tool's position and orientation error along the way and after it
//! settles, the joints against their limits, the cycles whose hard problem was relaxed or
//! failed, and the active-set solver against Clarabel (KKT and agreement) on the problems of
//! the run.

use clarabel::solver::DefaultSettingsBuilder;
use nalgebra::{Rotation3, SMatrix, Vector3};
use planner_svc::orientation::{
    masked_goal, orientation_error, orientation_reference, OrientationGains, OrientationMask,
    OrientationTrajectory,
};
use planner_svc::planner::PlannerParams;
use planner_svc::qp::backend::CycleSolver;
use planner_svc::qp::bounds::Interval;
use planner_svc::qp::interior_point::ClarabelSolver;
use planner_svc::qp::kkt::KktResiduals;
use planner_svc::qp::problem::DenseQp;
use planner_svc::qp::solver::QpSolver;
use planner_svc::qp::{
    CycleState, DirectionLimits, Formulation, QpParams, ToolTask, NQ_ARM, N_DIR, N_DIR_ARM,
};
use planner_svc::trajectory::{ee_reference, MinimumJerk};
use shared_types::config::Config;
use shared_types::NQ;
use tita_model::pose::{coord, PoseKinematics, Tilt};
use tita_model::{home_configuration, RobotModel, BUILTIN_URDF};

type ArmFormulation = Formulation<NQ_ARM, N_DIR_ARM>;

/// The whole arm's parameters: the paper problem's from the configuration, J4..J6 with their
/// URDF ranges and the limits and posture terms of J1..J3.
fn arm_params(cfg: &Config, model: &RobotModel) -> QpParams<NQ_ARM, N_DIR_ARM> {
    let paper = PlannerParams::new(cfg, model).qp;
    let extend = |v: [f64; NQ], arm: f64| {
        let mut out = [arm; NQ_ARM];
        out[..NQ].copy_from_slice(&v);
        out
    };
    let dirs = |v: [f64; N_DIR]| {
        let mut out = [v[N_DIR - 1]; N_DIR_ARM];
        out[..N_DIR].copy_from_slice(&v);
        out
    };
    let mut position = [None; N_DIR_ARM];
    position[..N_DIR].copy_from_slice(&paper.limits.position);
    for k in 3..6 {
        let r = model.arm_ranges[k];
        position[N_DIR + k - 3] = Some(Interval::new(r.lower_rad, r.upper_rad));
    }
    let mut q_nominal = extend(paper.q_nominal, 0.0);
    q_nominal[coord::J1 + 3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
    QpParams {
        dt_s: paper.dt_s,
        rolling: paper.rolling,
        limits: DirectionLimits {
            position,
            velocity: dirs(paper.limits.velocity),
            accel: dirs(paper.limits.accel),
            braking_fraction: paper.limits.braking_fraction,
        },
        epsilon: paper.epsilon,
        height_approach_s: paper.height_approach_s,
        joint_approach_s: JOINT_APPROACH_S,
        posture_weight: extend(paper.posture_weight, paper.posture_weight[NQ - 1]),
        posture_kp: extend(paper.posture_kp, paper.posture_kp[NQ - 1]),
        posture_kd: extend(paper.posture_kd, paper.posture_kd[NQ - 1]),
        q_nominal,
        redundancy_weight: extend(paper.redundancy_weight, paper.redundancy_weight[NQ - 1]),
    }
}

/// The arm joints' approach time constant, s.
const JOINT_APPROACH_S: f64 = 0.1;
/// Weight of the orientation rows relative to the position's in a relaxed cycle: the position
/// comes first (1 rad/s² of orientation counts as 0.1 m/s² of position).
const ORIENTATION_RELAXED_WEIGHT: f64 = 0.01;

const ORIENTATION_GAINS: OrientationGains = OrientationGains {
    kp: 400.0,
    kd: 40.0,
    error_max_rad: 0.3,
    feedback_max_radps2: 30.0,
};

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

/// Drives the robot from home to `target` (reach in `duration_s`, then holds for 2 s).
fn run(target: &Target, duration_s: f64) -> Measured {
    let cfg = Config::default();
    let model = RobotModel::from_urdf_str(BUILTIN_URDF).expect("urdf");
    let ranges = model.arm_ranges;
    let kin = PoseKinematics::new(model.clone());
    let f = ArmFormulation::new(arm_params(&cfg, &model));
    let gains = PlannerParams::new(&cfg, &model).gains;
    let dt = cfg.timing.dt_s;

    let home7 = home_configuration(&cfg.robot);
    let mut q = [0.0; NQ_ARM];
    q[..NQ].copy_from_slice(&home7);
    q[coord::J1 + 3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
    let mut qd = [0.0; NQ_ARM];
    let mut qdd_prev = [0.0; NQ_ARM];

    let start = kin.evaluate(&q, &qd, Tilt::default());
    let goal_m = start.position_m + target.offset_m;
    let goal_rot = masked_goal(&start.rotation, &target.rotation, target.mask);
    let path = MinimumJerk::new(start.position_m, goal_m, duration_s);
    let turn = OrientationTrajectory::new(start.rotation, goal_rot, duration_s);

    let (hard_qp, hp, ha) = ArmFormulation::hard_structure();
    let (soft_qp, sp, sa) = ArmFormulation::soft_structure();
    let (mut hard_qp, mut soft_qp) = (hard_qp, soft_qp);
    let mut hard: Option<CycleSolver<NQ_ARM>> = None;
    let mut soft: Option<CycleSolver<NQ_ARM>> = None;
    let mut m = Measured::default();
    let cycles = ((duration_s + 2.0) / dt).round() as usize;
    for i in 0..cycles {
        let t = i as f64 * dt;
        let pose = kin.evaluate(&q, &qd, Tilt::default());
        let p_ref = path.sample(t);
        let o_ref = turn.sample(t);
        let e_m = (p_ref.position_m - pose.position_m).norm();
        let e_rad = orientation_error(&pose.rotation, &o_ref.rotation, target.mask).norm();
        m.tracking_max_m = m.tracking_max_m.max(e_m);
        m.tracking_max_rad = m.tracking_max_rad.max(e_rad);
        if t > duration_s + 1.0 {
            let e_goal_m = (goal_m - pose.position_m).norm();
            let e_goal_rad =
                orientation_error(&pose.rotation, &target.rotation, target.mask).norm();
            m.steady_max_m = m.steady_max_m.max(e_goal_m);
            m.steady_max_rad = m.steady_max_rad.max(e_goal_rad);
        }

        let lin_vel = pose.twist.fixed_rows::<3>(0).into_owned();
        let ang_vel = pose.twist.fixed_rows::<3>(3).into_owned();
        let a_ref = ee_reference(&p_ref, &pose.position_m, &lin_vel, &gains);
        let w_ref = orientation_reference(
            &o_ref,
            &pose.rotation,
            &ang_vel,
            target.mask,
            &ORIENTATION_GAINS,
        );
        let j_lin: SMatrix<f64, 3, NQ_ARM> = pose.jacobian.fixed_rows::<3>(0).into_owned();
        let j_ang: SMatrix<f64, 3, NQ_ARM> = pose.jacobian.fixed_rows::<3>(3).into_owned();
        let task = ToolTask::position(
            &j_lin,
            &pose.jdot_qd.fixed_rows::<3>(0).into_owned(),
            &a_ref,
        )
        .with_orientation(
            &j_ang,
            &pose.jdot_qd.fixed_rows::<3>(3).into_owned(),
            &pose.rotation,
            target.mask,
            &w_ref,
            true,
            ORIENTATION_RELAXED_WEIGHT,
        );
        let state = CycleState { q, qd, qdd_prev };
        let bounds = f.direction_bounds(&state);
        f.fill_hard(&state, &task, &bounds, &mut hard_qp);
        let hard = hard.get_or_insert_with(|| {
            CycleSolver::new(&hard_qp, hp.clone(), ha.clone(), &cfg.planner.solver).expect("solver")
        });
        let r = hard.solve(&hard_qp).expect("solve");
        let x: Vec<f64> = if r.outcome.is_success() {
            if i % 97 == 0 {
                check_against_clarabel(&hard_qp, hard.x(), hard.z(), &mut m);
            }
            hard.x().to_vec()
        } else {
            m.relaxed += 1;
            f.fill_soft(&state, &task, &bounds, 100.0, &mut soft_qp);
            let soft = soft.get_or_insert_with(|| {
                CycleSolver::new(&soft_qp, sp.clone(), sa.clone(), &cfg.planner.solver)
                    .expect("solver")
            });
            let r = soft.solve(&soft_qp).expect("solve");
            if !r.outcome.is_success() {
                m.failed += 1;
            }
            soft.x().to_vec()
        };
        for k in 0..NQ_ARM {
            qd[k] += x[k] * dt;
            q[k] += qd[k] * dt;
        }
        qdd_prev.copy_from_slice(&x);
        for (k, r) in ranges.iter().enumerate() {
            let v = q[coord::J1 + k];
            let excess = (r.lower_rad - v).max(v - r.upper_rad).max(0.0);
            m.limit_excess_rad = m.limit_excess_rad.max(excess);
        }
    }
    m.fallbacks = hard.map_or(0, |s| s.fallbacks()) + soft.map_or(0, |s| s.fallbacks());
    m
}

/// The active-set point against KKT and against Clarabel at tight tolerances.
fn check_against_clarabel(qp: &DenseQp, x: &[f64], z: &[f64], m: &mut Measured) {
    let res = KktResiduals::evaluate(qp, x, z);
    assert!(res.holds(qp, x, 1e-9), "KKT: {res:?}");
    let (_, p, a) = ArmFormulation::hard_structure();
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
    vec![
        Target {
            name: "hold",
            offset_m: Vector3::zeros(),
            rotation: Rotation3::identity(),
            mask: OrientationMask::NONE,
        },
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

#[test]
fn six_d_reaches_over_the_workspace_converge() {
    println!(
        "{:<22} {:>10} {:>11} {:>10} {:>11} {:>7} {:>6} {:>9} {:>9}",
        "target",
        "track mm",
        "track mrad",
        "steady mm",
        "steady mrad",
        "relaxed",
        "failed",
        "limit rad",
        "clarabel"
    );
    for target in targets() {
        let m = run(&target, 3.0);
        println!(
            "{:<22} {:>10.3} {:>11.3} {:>10.5} {:>11.5} {:>7} {:>6} {:>9.1e} {:>9.1e} ({} checked)",
            target.name,
            m.tracking_max_m * 1e3,
            m.tracking_max_rad * 1e3,
            m.steady_max_m * 1e3,
            m.steady_max_rad * 1e3,
            m.relaxed,
            m.failed,
            m.limit_excess_rad,
            m.clarabel_gap,
            m.kkt_checked
        );
        let name = target.name;
        assert_eq!(m.failed, 0, "{name}");
        assert_eq!(m.fallbacks, 0, "{name}");
        assert!(m.limit_excess_rad < 1e-9, "{name}");
        assert!(m.clarabel_gap < 1e-5, "{name}: {m:?}");
        // The targets: steady 0.1 mm and 1 mrad, tracking 5 mm and 10 mrad.
        assert!(
            m.steady_max_m < 1e-4 && m.steady_max_rad < 1e-3,
            "{name}: {m:?}"
        );
        assert!(
            m.tracking_max_m < 5e-3 && m.tracking_max_rad < 10e-3,
            "{name}: {m:?}"
        );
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
